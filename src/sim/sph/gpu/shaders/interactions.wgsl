// Stage `interactions`: the rates of every real particle, gathered over its neighbours in
// the 3^D cells around it (no float atomics: each invocation writes only its own rates).
// Continuity (Eq. 64), momentum with Monaghan viscosity (Eq. 70), energy, XSPH; with
// several media the volume-weighted form (Colagrossi & Landrini 2003). The same equations
// as SphSolver::interactions on the CPU; with a variable h each pair at the mean of the
// two particles' h (`h_of`).

@compute @workgroup_size(WG)
fn interactions(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_id) lid: vec3<u32>) {
    let a = flat_index(wg, nwg, lid);
    if (a >= P.n) { return; }
    // Adami wall particles take their state from the fluid each step (stage `walls`).
    if ((role_of(a) & ROLE_ADAMI) != 0u) {
        rates_a[a] = vec4<f32>(0.0);
        rates_b[a] = vec4<f32>(0.0);
        vel_half[a].w = 0.0;
        return;
    }
    let A = item(a);
    let boundary = a >= P.n_fluid;
    let ma = medium(A.medium);
    let rhoa = ma.rho_ref + A.rho_s;
    let pa_g = gauge_pressure(ma, A.rho_s, A.e_s);
    let pa = P.p0 + pa_g;
    let ca = sound_speed(ma, rhoa, pa);
    // Momentum uses the gauge pressure plus p_offset (0, or p0 for absolute pressure): never
    // p0 added and taken away again, which would round p' to float32's step at p0 (8 mPa).
    // Energy uses the absolute pressure.
    let pa_m = (pa_g + P.p_offset) / (rhoa * rhoa);
    let pa_e = pa / (rhoa * rhoa);
    let eta2 = 0.01 * P.h * P.h;
    let ha = h_of(A.mass, rhoa);
    var acc = vec3<f32>(0.0);
    var xs = vec3<f32>(0.0);
    var drho = 0.0;
    var drho_axis = vec3<f32>(0.0);
    var de = 0.0;
    var mu_max = 0.0;
    var visited = 0u;
    let xa = absolute(A.origin, A.disp);
    var near = neighbours(xa);
    loop {
        let b = next_neighbour(&near);
        if (b == NO_NEIGHBOUR) { break; }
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
        if (dist == 0.0) { continue; }
        // The pair's smoothing length: fixed, or the mean h of the two (Eq. 92).
        var hab = P.h;
        var norm_ab = P.norm;
        var support_ab = P.support;
        if (P.variable_h == 1u) {
            hab = 0.5 * (ha + h_of(B.mass, medium(B.medium).rho_ref + B.rho_s));
            norm_ab = norm_at(hab);
            support_ab = support_at(hab);
        }
        if (dist >= support_ab) { continue; }
        visited += 1u;
        let vab = A.vel - B.vel;
        let mm = medium(B.medium);
        let rhob = mm.rho_ref + B.rho_s;
        let pb_g = gauge_pressure(mm, B.rho_s, B.e_s);
        let pb = P.p0 + pb_g;
        let grad = rab * (kernel_derivative_at(dist, hab, norm_ab) / dist);
        let vdotr = dot(vab, rab);
        var pi = 0.0;
        if (vdotr < 0.0 && (P.alpha > 0.0 || P.beta > 0.0)) {
            let mu = hab * vdotr / (dist * dist + 0.01 * hab * hab);
            mu_max = max(mu_max, -mu);
            let cbar = 0.5 * (ca + sound_speed(mm, rhob, pb));
            let rhobar = 0.5 * (rhoa + rhob);
            pi = (-P.alpha * cbar * mu + P.beta * mu * mu) / rhobar;
        }
        let mb = B.mass;
        let vg = dot(vab, grad);
        if (P.n_media > 1u) {
            // The neighbour enters by its volume m_b / rho_b, so a heavy medium's
            // particles do not set a light one's density rate across an interface.
            let vb = mb / rhob;
            let div = vb * vg;
            acc -= grad * (vb / rhoa * (pa_g + pb_g + 2.0 * P.p_offset) + mb * pi);
            drho += rhoa * div;
            drho_axis += (rhoa * vb) * vab * grad;
            de += pa / rhoa * div + 0.5 * mb * pi * vg;
        } else if (P.stabilisation == STAB_RIEMANN) {
            // Zhang, Hu & Adams 2017 along e_ab (a towards b), as on the CPU; the
            // pressure jump from the gauge pressures (no p0 to cancel).
            let e_ab = rab * (-1.0 / dist);
            let du = dot(vab, e_ab);
            let cbar = 0.5 * (ca + sound_speed(mm, rhob, pb));
            let z = 0.5 * (rhoa + rhob) * cbar;
            let limiter = min(P.stab_a * max(du, 0.0) / cbar, 1.0);
            let p_diss = 0.5 * limiter * z * du;
            var u_diss = (pa_g - pb_g) / (2.0 * z);
            if (P.stab_b == 1u) { u_diss = u_diss * limiter; }
            let rel_grad = dot(0.5 * vab - e_ab * u_diss, grad);
            let k = 2.0 * mb / (rhoa * rhob);
            let p_star_g = 0.5 * (pa_g + pb_g) + p_diss;
            acc -= grad * (k * (p_star_g + P.p_offset) + mb * pi);
            drho += 2.0 * rhoa * (mb / rhob) * rel_grad;
            drho_axis += (2.0 * rhoa * (mb / rhob)) * (0.5 * vab - e_ab * u_diss) * grad;
            de += k * (P.p0 + p_star_g) * rel_grad + 0.5 * mb * pi * vg;
        } else {
            let inv_rhob2 = 1.0 / (rhob * rhob);
            acc -= grad * (mb * (pa_m + (pb_g + P.p_offset) * inv_rhob2 + pi));
            drho += mb * vg;
            drho_axis += mb * vab * grad;
            de += 0.5 * mb * (pa_e + pb * inv_rhob2 + pi) * vg;
        }
        // delta-SPH (Molteni & Colagrossi 2009) between the fluid and its images only:
        // a discrete Laplacian of rho, e along the adiabat (de = p / rho^2 d rho).
        if (P.stabilisation == STAB_DELTA && !boundary
            && (b < P.n_fluid || (b >= P.n && images[b - P.n].x < P.n_fluid))) {
            let diff = A.rho_s - B.rho_s;
            let dd = P.stab_a * diff * dot(rab, grad) / (dist * dist + eta2) * (mb / rhob);
            drho += dd;
            drho_axis += (P.stab_a * diff / (dist * dist + eta2) * (mb / rhob)) * rab * grad;
            de += pa_e * dd;
        }
        if (P.xsph > 0.0) {
            xs -= vab * (P.xsph * mb / (0.5 * (rhoa + rhob)) * kernel_value_at(dist, hab, norm_ab));
        }
    }
    if (boundary) {
        acc = vec3<f32>(0.0);
        xs = vec3<f32>(0.0);
    } else {
        acc += P.gravity.xyz;
        // Face-force walls, along each face's normal (as SphSolver::interactions). A
        // first-principle face within reach keeps its distance and |grad gamma| for the
        // edge and corner corrections, then acts.
        var fp_dist = array<f32, 6>(-1.0, -1.0, -1.0, -1.0, -1.0, -1.0);
        var fp_grad = array<f32, 6>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for (var k = 0u; k < P.n_faces; k++) {
            let f = P.faces_a[k];
            let d = u32(f.x);
            let inward = f.y;
            let model = face_model(k);
            let parts = face_offsets(k, A.origin, A.disp);
            let dist = parts.x + parts.y;
            if (model == FACE_LENNARD_JONES && dist < P.lj_r0) {
                // D (q^12 - q^4) / r, q = r0 / r. A fluid particle rests at q = 1, where the
                // force is a difference of two equal terms and its slope 8 D / r0^2 is
                // steep: from r0 - r formed without cancellation (the lattice site's offset
                // first), q^12 - q^4 = q^4 ((1 + x)^8 - 1) with x = (r0 - r) / r, and
                // (1 + x)^(2k) - 1 = y (2 + y) with y = (1 + x)^k - 1, three times.
                let r = max(dist, 1e-3 * P.lj_r0);
                let q = P.lj_r0 / r;
                let q4 = q * q * q * q;
                var bracket = q4 * q4 * q4 - q4;
                if (dist > 0.5 * P.lj_r0) {
                    let y = ((P.lj_r0 - parts.x) - parts.y) / dist;
                    let y2 = y * (2.0 + y);
                    let y4 = y2 * (2.0 + y2);
                    bracket = q4 * (y4 * (2.0 + y4));
                }
                acc[d] += inward * P.lj_d * bracket / r;
            } else if (model == FACE_MONAGHAN && dist < 2.0 * P.h) {
                let q = max(dist / (2.0 * P.h), 1e-6);
                acc[d] += inward * P.mk_a * (1.0 - q) / sqrt(q);
            } else if (model >= FACE_FIRST_PRINCIPLE && dist < P.support) {
                fp_dist[k] = max(dist, 0.0);
                fp_grad[k] = face_lookup(dist, model - FACE_FIRST_PRINCIPLE);
            }
        }
        // Where faces on two (three) axes are in reach, each face's half-space counts the
        // region beyond the others: take out the edges, add back the corner (lattice
        // tables where all the faces are lattice ones).
        if (P.tables.x > 0u) {
            for (var i = 0u; i < P.n_faces; i++) {
                if (fp_dist[i] < 0.0) { continue; }
                let ai = u32(P.faces_a[i].x);
                for (var j = i + 1u; j < P.n_faces; j++) {
                    let aj = u32(P.faces_a[j].x);
                    if (fp_dist[j] < 0.0 || aj == ai) { continue; }
                    let lat2 = is_lattice_face(i) && is_lattice_face(j);
                    let c2 = select(0u, 1u, lat2);
                    fp_grad[i] -= edge_lookup(fp_dist[i], fp_dist[j], c2);
                    fp_grad[j] -= edge_lookup(fp_dist[j], fp_dist[i], c2);
                    for (var l = j + 1u; l < P.n_faces; l++) {
                        let al = u32(P.faces_a[l].x);
                        if (fp_dist[l] < 0.0 || al == ai || al == aj) { continue; }
                        let c3 = select(0u, 1u, lat2 && is_lattice_face(l));
                        fp_grad[i] += corner_lookup(fp_dist[i], fp_dist[j], fp_dist[l], c3);
                        fp_grad[j] += corner_lookup(fp_dist[j], fp_dist[i], fp_dist[l], c3);
                        fp_grad[l] += corner_lookup(fp_dist[l], fp_dist[i], fp_dist[j], c3);
                    }
                }
            }
        }
        for (var k = 0u; k < P.n_faces; k++) {
            if (fp_dist[k] < 0.0) { continue; }
            // grad gamma_a = |grad gamma| n, n into the fluid; the wall's pressure and
            // density are the particle's own (thesis Eq. 98-100), its normal velocity the
            // wall's or, mirrored (factor 2), 2 v_wall - v_a.
            let d = u32(P.faces_a[k].x);
            let g = fp_grad[k] * P.faces_a[k].y;
            // A locally reacting face recedes under the particle's overpressure (u.n =
            // p' / Z; faces_a.w = 1 / Z, 0 for a rigid face).
            let v_wall = face_velocity(k) - P.faces_a[k].y * P.faces_a[k].w * pa_g;
            let closing = P.faces_b[k].w * (v_wall - A.vel[d]);
            acc[d] += 2.0 * (pa_g + P.p_offset) / rhoa * g;
            drho += rhoa * closing * g;
            drho_axis[d] += rhoa * closing * g;
            de += pa / rhoa * closing * g;
        }
    }
    rates_a[a] = vec4<f32>(acc, drho);
    rates_b[a] = vec4<f32>(xs, de);
    if (P.n_sponges > 0u) { split_rates[a] = vec4<f32>(drho_axis, 0.0); }
    vel_half[a].w = mu_max;
    // The staggered second pass visits the same pairs again: counted once.
    if (P.state != STATE_HALF) { atomicAdd(&C.counters[COUNTER_PAIRS], visited); }
}
