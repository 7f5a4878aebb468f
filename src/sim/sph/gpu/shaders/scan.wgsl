// Stage `neighbours` (prefix sum): cell_start = exclusive scan of cell_count, in three
// passes: scan each block of WG cells and keep its total, scan the block totals (one
// workgroup, WG at a time), add each block's offset. cell_start[cells] = all items.

var<workgroup> part: array<u32, WG>;

fn block_scan(lid: u32, value: u32) -> u32 {
    // Inclusive Hillis-Steele scan of part[], returns the exclusive value for lid.
    part[lid] = value;
    workgroupBarrier();
    for (var off = 1u; off < WG; off = off * 2u) {
        var add = 0u;
        if (lid >= off) { add = part[lid - off]; }
        workgroupBarrier();
        part[lid] = part[lid] + add;
        workgroupBarrier();
    }
    return part[lid] - value;
}

@compute @workgroup_size(WG)
fn scan_blocks(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = flat_index(wg, nwg, lid);
    let block = wg.y * nwg.x + wg.x;
    var v = 0u;
    if (i < P.cells.w) { v = atomicLoad(&cell_count[i]); }
    let ex = block_scan(lid.x, v);
    if (i < P.cells.w) { cell_start[i] = ex; }
    if (lid.x == WG - 1u) { block_sums[block] = ex + v; }
}

@compute @workgroup_size(WG)
fn scan_sums(@builtin(local_invocation_id) lid: vec3<u32>) {
    let blocks = (P.cells.w + WG - 1u) / WG;
    var carry = 0u;
    for (var base = 0u; base < blocks; base += WG) {
        let i = base + lid.x;
        var v = 0u;
        if (i < blocks) { v = block_sums[i]; }
        let ex = block_scan(lid.x, v);
        let total = part[WG - 1u];
        if (i < blocks) { block_sums[i] = carry + ex; }
        carry += total;
        workgroupBarrier();
    }
    if (lid.x == 0u) { cell_start[P.cells.w] = carry; }
}

@compute @workgroup_size(WG)
fn scan_add(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
            @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = flat_index(wg, nwg, lid);
    let block = wg.y * nwg.x + wg.x;
    if (i < P.cells.w) { cell_start[i] = cell_start[i] + block_sums[block]; }
}
