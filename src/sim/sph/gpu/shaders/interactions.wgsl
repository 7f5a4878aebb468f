// Stage `interactions`: the rates of every real particle, gathered over its neighbours in
// the 3^D cells around it (no float atomics: each invocation writes only its own rates).
// Continuity (Eq. 64), momentum with Monaghan viscosity (Eq. 70), energy, XSPH; the same
// equations as SphSolver::interactions on the CPU.

@compute @workgroup_size(256)
fn interactions(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_id) lid: vec3<u32>) {
    let a = flat_index(wg, nwg, lid);
    if (a >= P.n) { return; }
    // Adami wall particles take their state from the fluid each step (stage `walls`).
    if ((u32(disp[a].w) & 4u) != 0u) {
        rates_a[a] = vec4<f32>(0.0);
        rates_b[a] = vec4<f32>(0.0);
        vel_half[a].w = 0.0;
        return;
    }
    let A = item(a);
    let boundary = a >= P.n_fluid;
    let rhoa = P.rho_ref + A.rho_s;
    let pa_g = gauge_pressure(A.rho_s, A.e_s);
    let pa = P.p0 + pa_g;
    let ca = sound_speed(rhoa, pa);
    // Momentum uses the gauge pressure plus p_offset (0, or p0 for absolute pressure): never
    // p0 added and taken away again, which would round p' to float32's step at p0 (8 mPa).
    // Energy uses the absolute pressure.
    let pa_m = (pa_g + P.p_offset) / (rhoa * rhoa);
    let pa_e = pa / (rhoa * rhoa);
    let eta2 = 0.01 * P.h * P.h;
    var acc = vec3<f32>(0.0);
    var xs = vec3<f32>(0.0);
    var drho = 0.0;
    var de = 0.0;
    var mu_max = 0.0;
    var visited = 0u;
    let xa = absolute(A.origin, A.disp);
    let block = cell_block(xa);
    let lo = block.lo;
    let hi = block.hi;
    for (var z = lo.z; z <= hi.z; z++) {
    for (var y = lo.y; y <= hi.y; y++) {
    for (var x = lo.x; x <= hi.x; x++) {
        let cell = cell_index(vec3<i32>(x, y, z));
        let start = cell_start[cell];
        let end = cell_start[cell + 1u];
        for (var s = start; s < end; s++) {
            let b = sorted[s];
            if (b == a) { continue; }
            // A wall particle feels only the fluid and its images.
            if (boundary && b >= P.n_fluid && b < P.n) { continue; }
            let B = item(b);
            var rab: vec3<f32>;
            if (P.naive == 1u) {
                rab = absolute(A.origin, A.disp) - absolute(B.origin, B.disp);
            } else {
                rab = (A.origin - B.origin) + (A.disp - B.disp);
            }
            let dist = length(rab);
            if (dist >= P.support || dist == 0.0) { continue; }
            visited += 1u;
            let vab = A.vel - B.vel;
            let rhob = P.rho_ref + B.rho_s;
            let pb_g = gauge_pressure(B.rho_s, B.e_s);
            let pb = P.p0 + pb_g;
            let grad = rab * (kernel_derivative(dist) / dist);
            let vdotr = dot(vab, rab);
            var pi = 0.0;
            if (vdotr < 0.0 && (P.alpha > 0.0 || P.beta > 0.0)) {
                let mu = P.h * vdotr / (dist * dist + eta2);
                mu_max = max(mu_max, -mu);
                let cbar = 0.5 * (ca + sound_speed(rhob, pb));
                let rhobar = 0.5 * (rhoa + rhob);
                pi = (-P.alpha * cbar * mu + P.beta * mu * mu) / rhobar;
            }
            let inv_rhob2 = 1.0 / (rhob * rhob);
            let mb = B.mass;
            acc -= grad * (mb * (pa_m + (pb_g + P.p_offset) * inv_rhob2 + pi));
            let vg = dot(vab, grad);
            drho += mb * vg;
            de += 0.5 * mb * (pa_e + pb * inv_rhob2 + pi) * vg;
            if (P.xsph > 0.0) {
                xs -= vab * (P.xsph * mb / (0.5 * (rhoa + rhob)) * kernel_value(dist));
            }
        }
    }
    }
    }
    if (boundary) {
        acc = vec3<f32>(0.0);
        xs = vec3<f32>(0.0);
    } else {
        acc += P.gravity.xyz;
    }
    rates_a[a] = vec4<f32>(acc, drho);
    rates_b[a] = vec4<f32>(xs, de);
    vel_half[a].w = mu_max;
    atomicAdd(&C.counters[4], visited);
}
