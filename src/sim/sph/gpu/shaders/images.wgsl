// Stage `neighbours` (mirror walls): every fluid particle within the kernel's reach of a
// mirror face gets an image there; near several corner faces on distinct axes, also the
// images of their combinations (the same subsets as SphSolver::build_images_and_grid).
// Images are appended with an atomic counter; past the buffer's capacity the overflow is
// counted and the host stops the run with a clear error.

fn distinct_axes(mask: u32) -> bool {
    var seen = 0u;
    for (var k = 0u; k < P.n_mirrors; k++) {
        if ((mask & (1u << k)) == 0u) { continue; }
        let bit = 1u << axis_of(k);
        if ((seen & bit) != 0u) { return false; }
        seen = seen | bit;
    }
    return true;
}

fn all_corner(mask: u32) -> bool {
    for (var k = 0u; k < P.n_mirrors; k++) {
        if ((mask & (1u << k)) != 0u && P.mirror_b[k].y < 0.5) { return false; }
    }
    return true;
}

@compute @workgroup_size(WG)
fn images_build(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_id) lid: vec3<u32>) {
    let a = flat_index(wg, nwg, lid);
    if (a >= P.n_fluid || P.n_mirrors == 0u) { return; }
    var near = 0u;
    for (var k = 0u; k < P.n_mirrors; k++) {
        let d = axis_of(k);
        let pl = plane(k);
        // Distance to the plane in split form: (o - rest) + (d - plane displacement).
        let dist = (origin[a][d] - pl.x) + (disp[a][d] - pl.y);
        if (abs(dist) < P.reach) { near = near | (1u << k); }
    }
    var subset = near;
    loop {
        if (subset == 0u) { break; }
        let single = countOneBits(subset) == 1u;
        if (single || (all_corner(subset) && distinct_axes(subset))) {
            let slot = atomicAdd(&C.counters[COUNTER_IMAGES], 1u);
            if (slot < P.image_capacity) {
                images[slot] = vec2<u32>(a, subset);
            } else {
                atomicAdd(&C.counters[COUNTER_OVERFLOW], 1u);
            }
        }
        subset = (subset - 1u) & near;
    }
}
