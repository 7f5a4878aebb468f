// Stage `walls` (Adami, Hu & Adams 2012, Eq. 27): each Adami wall particle takes the
// Shepard average of its fluid neighbours' gauge pressure plus the hydrostatic term
// (g - a_w) . sum rho_f r_wf W_wf, the density and energy of the adiabat through that
// pressure, and a free-slip velocity (the fluid's, its normal part mirrored about the
// wall's motion). The same as SphSolver::adami_walls, in gauge form.

@compute @workgroup_size(WG)
fn adami_walls(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_id) lid: vec3<u32>) {
    let w = flat_index(wg, nwg, lid);
    if (w < P.n_fluid || w >= P.n) { return; }
    let r = role_of(w);
    if ((r & ROLE_ADAMI) == 0u) { return; }
    var body = P.gravity.xyz;
    if ((r & ROLE_PISTON) != 0u) { body = body - along_piston(wall().z); }
    let W = item(w);
    let xw = absolute(W.origin, W.disp);
    var num = 0.0;
    var den = 0.0;
    var v = vec3<f32>(0.0);
    var near = neighbours(xw);
    loop {
        let f = next_neighbour(&near);
        if (f == NO_NEIGHBOUR) { break; }
        // Fluid particles and their images, not other walls.
        if (f >= P.n_fluid && f < P.n) { continue; }
        let F = item(f);
        var rwf: vec3<f32>;
        if (P.naive == 1u) {
            rwf = xw - absolute(F.origin, F.disp);
        } else {
            rwf = (W.origin - F.origin) + (W.disp - F.disp);
        }
        let dist = length(rwf);
        if (dist >= P.support) { continue; }
        let k = kernel_value(dist);
        let mf = medium(F.medium);
        let rho_f = mf.rho_ref + F.rho_s;
        num += (gauge_pressure(mf, F.rho_s, F.e_s) + rho_f * dot(body, rwf)) * k;
        v += F.vel * k;
        den += k;
    }
    if (den == 0.0) {
        return; // keeps its state
    }
    var pw = num / den;
    v = v / den;
    for (var d = 0u; d < P.dims; d++) {
        let lo = face_plane(d, true);
        let hi = face_plane(d, false);
        if (xw[d] < lo.x) {
            v[d] = 2.0 * lo.y - v[d];
        } else if (xw[d] > hi.x) {
            v[d] = 2.0 * hi.y - v[d];
        }
    }
    // The adiabat through p0 + pw of the wall's medium (the scene's), as deviations: rho'
    // and e'.
    let m = medium(0u);
    var rho_s: f32;
    var e_s: f32;
    if (m.liquid) {
        rho_s = m.rho0 * pow1p_m1(pw / m.tait_b, 1.0 / m.gamma);
        e_s = 0.0;
    } else {
        // A gas keeps a positive pressure.
        pw = max(pw, 1e-6 * P.p0 - P.p0);
        rho_s = m.rho0 * pow1p_m1(pw / P.p0, 1.0 / m.gamma);
        let rho = m.rho0 + rho_s;
        // e - e0 = (p' rho0 - p0 rho') / ((gamma - 1) rho0 rho)
        e_s = (pw * m.rho0 - P.p0 * rho_s) / ((m.gamma - 1.0) * m.rho0 * rho);
    }
    if (P.naive == 1u) {
        rho_s = rho_s + m.rho0;
        e_s = e_s + m.e0;
    }
    var t = thermo[w];
    t.z = rho_s;
    t.w = e_s;
    thermo[w] = t;
    // The staggered integrator's second pass reads the half-step velocities (`velocity`).
    if (P.state == STATE_HALF) {
        vel_half[w] = vec4<f32>(v, vel_half[w].w);
    } else {
        vel_now[w] = vec4<f32>(v, vel_now[w].w);
    }
}
