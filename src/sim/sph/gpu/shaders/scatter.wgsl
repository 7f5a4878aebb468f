// Stage `neighbours` (counting sort): each item takes a slot in its cell's range of
// `sorted`; the per-cell counts run down to zero as the slots are taken.

@compute @workgroup_size(WG)
fn scatter(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
           @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = flat_index(wg, nwg, lid);
    let total = P.n + min(atomicLoad(&C.counters[COUNTER_IMAGES]), P.image_capacity);
    if (i >= total) { return; }
    let c = cell_of[i];
    let k = atomicSub(&cell_count[c], 1u) - 1u;
    sorted[cell_start[c] + k] = i;
}

// Stage `neighbours`, after `scatter`: each cell's slots in particle order. The atomic
// count-down hands out the slots in whatever order the invocations run, so without this
// the neighbour sums' order, and float32's rounding of them, would change from run to run
// (a run that blows up would then leave at another place each time). Images, whose slots
// `images_build` hands out as atomically, go by their source and faces. One invocation per
// cell, an insertion sort over its few members.
fn order_key(i: u32) -> u32 {
    if (i < P.n) { return i; }
    let img = images[i - P.n];
    return P.n + img.x * 64u + img.y;
}

@compute @workgroup_size(WG)
fn order_cells(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_id) lid: vec3<u32>) {
    let c = flat_index(wg, nwg, lid);
    if (c >= P.cells.w) { return; }
    let lo = cell_start[c];
    let hi = cell_start[c + 1u];
    for (var i = lo + 1u; i < hi; i++) {
        let v = sorted[i];
        let key = order_key(v);
        var j = i;
        while (j > lo && order_key(sorted[j - 1u]) > key) {
            sorted[j] = sorted[j - 1u];
            j -= 1u;
        }
        sorted[j] = v;
    }
}
