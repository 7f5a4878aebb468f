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
