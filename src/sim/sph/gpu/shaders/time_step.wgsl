// Stage `time step` (Eq. 88-89): each fluid particle's bound on dt, reduced to the smallest
// in the workgroup, then across workgroups with atomicMin on the bits (a positive float's
// bits order like the float). The host multiplies by the CFL number.

var<workgroup> smallest: array<f32, WG>;

@compute @workgroup_size(WG)
fn time_step(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
             @builtin(local_invocation_id) lid: vec3<u32>) {
    let a = flat_index(wg, nwg, lid);
    var bound = 3.4e38;
    if (a < P.n_fluid) {
        let t = thermo[a];
        let m = medium(medium_of(a));
        let rho = m.rho_ref + t.z;
        let p = P.p0 + gauge_pressure(m, t.z, t.w);
        let c = sound_speed(m, rho, p);
        let mu = vel_half[a].w;
        let h = h_of(origin[a].w, rho);
        bound = h / (c + 0.6 * (P.alpha * c + P.beta * mu));
        let f = length(rates_a[a].xyz);
        if (f > 0.0) {
            bound = min(bound, sqrt(h / f));
        }
        if (!(bound > 0.0)) {
            bound = 0.0; // NaN or negative: the host reports a collapsed step
        }
    }
    smallest[lid.x] = bound;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s / 2u) {
        if (lid.x < s) {
            smallest[lid.x] = min(smallest[lid.x], smallest[lid.x + s]);
        }
        workgroupBarrier();
    }
    if (lid.x == 0u) {
        atomicMin(&C.counters[COUNTER_DT_BITS], bitcast<u32>(smallest[0]));
    }
}
