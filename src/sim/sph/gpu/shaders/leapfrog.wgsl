// Stage `leapfrog` (Eq. 85-87), with the dt and kick stage `clock` set: kick to t + dt/2,
// drift to t + dt, predict at t + dt; then the health check of the new state (flags in
// C.counters[COUNTER_FLAGS], first offender in C.counters[COUNTER_FIRST_BAD]).
// Boundary particles keep their place, or move with the piston.

fn flag(a: u32, bit: u32) {
    atomicOr(&C.counters[COUNTER_FLAGS], bit);
    atomicMin(&C.counters[COUNTER_FIRST_BAD], a);
}

// A variable h past what the cell grid covers (P.h_limit) would miss neighbours.
fn check_h(a: u32, rho: f32) {
    if (P.variable_h == 1u && h_of(origin[a].w, rho) > P.h_limit) { flag(a, FLAG_H_RANGE); }
}

@compute @workgroup_size(WG)
fn leapfrog(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
            @builtin(local_invocation_id) lid: vec3<u32>) {
    let a = flat_index(wg, nwg, lid);
    if (a >= P.n) { return; }
    let ra = rates_a[a];
    let rb = rates_b[a];
    let dt = C.dt;
    let kick = C.kick;
    let first = C.first == 1u;
    var t = thermo[a];
    let m = medium(medium_of(a));
    // The staggered integrator leaves rho and e at t: stage `staggered` advances them.
    if (P.staggered == 0u) {
        if (first) {
            t.x = t.z;
            t.y = t.w;
        }
        var de = rb.w;
        if (m.liquid) { de = 0.0; }
        t.x = t.x + kick * ra.w;
        t.y = t.y + kick * de;
        t.z = t.x + 0.5 * dt * ra.w;
        t.w = t.y + 0.5 * dt * de;
        thermo[a] = t;
    }
    let r = role_of(a);
    var x = disp[a].xyz;
    if (r == 0u) {
        var vh = vel_half[a].xyz;
        if (first) { vh = vel_now[a].xyz; }
        vh = vh + ra.xyz * kick;
        vel_half[a] = vec4<f32>(vh, 0.0);
        x = x + (vh + rb.xyz) * dt;
        disp[a] = vec4<f32>(x, disp[a].w);
        vel_now[a] = vec4<f32>(vh + ra.xyz * (0.5 * dt), 0.0);
    } else if ((r & ROLE_PISTON) != 0u) {
        let w = wall();
        vel_half[a] = vec4<f32>(along_piston(w.w), 0.0);
        vel_now[a] = vec4<f32>(along_piston(w.y), 0.0);
        x = along_piston(w.x);
        // Summation density keeps the f64 positions' residuals (density.wgsl).
        if (P.summation == 1u) { x = x + rest[2u * a + 1u].xyz; }
        disp[a] = vec4<f32>(x, disp[a].w);
    }
    // Health: finite values, density within 1e-3 .. 1e3 of its medium's rho0, positive
    // internal energy, fluid inside its walls.
    let rho = m.rho_ref + t.z;
    let e = m.e_ref + t.w;
    let v = vel_now[a].xyz;
    let finite = abs(rho) < 3.0e38 && abs(e) < 3.0e38 && all(abs(x) < vec3<f32>(3.0e38))
        && all(abs(v) < vec3<f32>(3.0e38)) && rho == rho && e == e;
    if (!finite) { flag(a, FLAG_NOT_FINITE); return; }
    let ratio = rho / m.rho0;
    if (ratio < 1e-3 || ratio > 1e3) { flag(a, FLAG_DENSITY_RANGE); }
    if (!m.liquid && e <= 0.0) { flag(a, FLAG_ENERGY); }
    check_h(a, rho);
    if (r == 0u) {
        let xa = absolute(origin[a].xyz, x);
        for (var d = 0u; d < P.dims; d++) {
            let lo = face_plane(d, true).x;
            let hi = face_plane(d, false).x;
            if (xa[d] < lo - P.check_tolerance || xa[d] > hi + P.check_tolerance) {
                flag(a, FLAG_WALL);
            }
        }
    }
}

// Stage `staggered` (the staggered integrator, as SphSolver::step on the CPU): rho and e go
// from t to t + dt with the rates the second `interactions` pass found from the velocity at
// t + dt/2 at the drifted positions; both stored pairs hold the whole-step values.
@compute @workgroup_size(WG)
fn staggered(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
             @builtin(local_invocation_id) lid: vec3<u32>) {
    let a = flat_index(wg, nwg, lid);
    if (a >= P.n) { return; }
    let m = medium(medium_of(a));
    var de = rates_b[a].w;
    if (m.liquid) { de = 0.0; }
    var t = thermo[a];
    t.z = t.z + C.dt * rates_a[a].w;
    t.w = t.w + C.dt * de;
    t.x = t.z;
    t.y = t.w;
    thermo[a] = t;
    check_h(a, m.rho_ref + t.z);
}

// sigma of the damping zones on `axis` at an absolute position: the largest of that axis'
// zones it is in, sigma_max (depth / L)^order (as SpongeZone::sigma on the CPU).
fn sponge_sigma(x: vec3<f32>, axis: u32) -> f32 {
    var sigma = 0.0;
    for (var i = 0u; i < P.n_sponges; i++) {
        let a = P.sponge_a[i];
        if (u32(a.x) != axis) { continue; }
        let b = P.sponge_b[i];
        let into = (x[axis] - a.y) * a.z;
        if (into > 0.0) {
            sigma = max(sigma, b.x * pow(min(into * a.w, 1.0), b.y));
        }
    }
    return sigma;
}

// Stage `sponge` (absorbing faces), a split-field perfectly matched layer as
// SphSolver::sponge on the CPU: in a zone normal to an axis, sigma damps the velocity's
// component along it and the part of the density deviation that this component's
// divergence made (`split`, accumulated from `split_rates`), each times exp(-sigma dt); e
// loses what that density takes along the adiabat, (p / rho^2) d rho.
@compute @workgroup_size(WG)
fn sponge(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
          @builtin(local_invocation_id) lid: vec3<u32>) {
    let a = flat_index(wg, nwg, lid);
    if (a >= P.n_fluid) { return; }
    let x = absolute(origin[a].xyz, disp[a].xyz);
    let m = medium(medium_of(a));
    var t = thermo[a];
    var parts = split[a];
    let rates = split_rates[a];
    var vh = vel_half[a];
    var vn = vel_now[a];
    // The adiabat's slope p / rho^2 of the state before any axis takes its part.
    var p_over_rho2 = 0.0;
    if (!m.liquid) {
        let rho = m.rho_ref + t.z;
        p_over_rho2 = (P.p0 + gauge_pressure(m, t.z, t.w)) / (rho * rho);
    }
    var damped = false;
    for (var d = 0u; d < P.dims; d++) {
        let sigma = sponge_sigma(x, d);
        if (sigma <= 0.0) { continue; }
        damped = true;
        let f = exp(-sigma * C.dt);
        let part = parts[d] + C.dt * rates[d];
        let removed = part * (1.0 - f);
        parts[d] = part * f;
        t.y = t.y - p_over_rho2 * removed;
        t.w = t.w - p_over_rho2 * removed;
        t.x = t.x - removed;
        t.z = t.z - removed;
        vh[d] = vh[d] * f;
        vn[d] = vn[d] * f;
    }
    if (!damped) { return; }
    thermo[a] = t;
    split[a] = parts;
    vel_half[a] = vh;
    vel_now[a] = vn;
}
