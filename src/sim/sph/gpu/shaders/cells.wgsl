// Stage `neighbours` (grid): the cell of every real particle and image, and the count of
// items per cell (atomicAdd), for the counting sort.

@compute @workgroup_size(WG)
fn cells_count(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = flat_index(wg, nwg, lid);
    let total = P.n + min(atomicLoad(&C.counters[COUNTER_IMAGES]), P.image_capacity);
    if (i >= total) { return; }
    let it = item(i);
    let c = cell_index(cell_coords(absolute(it.origin, it.disp)));
    cell_of[i] = c;
    atomicAdd(&cell_count[c], 1u);
}
