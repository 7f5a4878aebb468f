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

// sigma of the damping zones at an absolute position: the largest of the zones it is in,
// sigma_max (depth / L)^order (as SpongeZone::sigma on the CPU).
fn sponge_sigma(x: vec3<f32>) -> f32 {
    var sigma = 0.0;
    for (var i = 0u; i < P.n_sponges; i++) {
        let a = P.sponge_a[i];
        let b = P.sponge_b[i];
        let into = (x[u32(a.x)] - a.y) * a.z;
        if (into > 0.0) {
            sigma = max(sigma, b.x * pow(min(into * a.w, 1.0), b.y));
        }
    }
    return sigma;
}

// Stage `sponge` (absorbing faces): each fluid particle in a damping zone relaxes its
// velocity, density and energy towards its medium's rest state, their departures from it
// multiplied by exp(-sigma dt), as SphSolver::sponge on the CPU.
@compute @workgroup_size(WG)
fn sponge(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
          @builtin(local_invocation_id) lid: vec3<u32>) {
    let a = flat_index(wg, nwg, lid);
    if (a >= P.n_fluid) { return; }
    let sigma = sponge_sigma(absolute(origin[a].xyz, disp[a].xyz));
    if (sigma <= 0.0) { return; }
    let f = exp(-sigma * C.dt);
    let m = medium(medium_of(a));
    // The rest state as stored deviations from rho_ref and e_ref.
    let rho_rest = m.rho0 - m.rho_ref;
    var e_rest = m.e0 - m.e_ref;
    var fe = f;
    if (m.liquid) { fe = 1.0; }
    var t = thermo[a];
    t.x = rho_rest + (t.x - rho_rest) * f;
    t.z = rho_rest + (t.z - rho_rest) * f;
    t.y = e_rest + (t.y - e_rest) * fe;
    t.w = e_rest + (t.w - e_rest) * fe;
    thermo[a] = t;
    vel_half[a] = vec4<f32>(vel_half[a].xyz * f, vel_half[a].w);
    vel_now[a] = vec4<f32>(vel_now[a].xyz * f, vel_now[a].w);
}
