// Probes and line points: Shepard interpolation (PHYSICS.md "Probes") of fluid particles
// and their images around each point (each at its own h, with a variable h); dynamic
// boundary particles carry no probe values.
// Writes per point (sum w, sum w p', sum w (rho - the scene medium's rho_ref), 0) and
// (sum w v, 0), in the slot of the batch's step.

@compute @workgroup_size(WG)
fn sample_points(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_id) lid: vec3<u32>) {
    let k = flat_index(wg, nwg, lid);
    if (k >= P.n_points) { return; }
    let xp = points[k].xyz;
    var acc = vec4<f32>(0.0);
    var vsum = vec3<f32>(0.0);
    var near = neighbours(xp);
    loop {
        let b = next_neighbour(&near);
        if (b == NO_NEIGHBOUR) { break; }
        if (b >= P.n_fluid && b < P.n) { continue; }
        let B = item(b);
        // (x_probe - o_b) - d_b: the probe's offset from the lattice site first.
        let r = length((xp - B.origin) - B.disp);
        let m = medium(B.medium);
        let rho_b = m.rho_ref + B.rho_s;
        let hb = h_of(B.mass, rho_b);
        if (r >= support_at(hb)) { continue; }
        let w = B.mass / rho_b * kernel_value_at(r, hb, norm_at(hb));
        // Density as a deviation from the scene medium's rho_ref, whatever B's medium.
        let rho_s = B.rho_s + m.rho_shift;
        acc += vec4<f32>(w, w * gauge_pressure(m, B.rho_s, B.e_s), w * rho_s, 0.0);
        vsum += B.vel * w;
    }
    // A batch's steps keep their samples side by side (slot C.step; 0 outside batches).
    let at = 2u * (C.step * P.n_points + k);
    samples[at] = acc;
    samples[at + 1u] = vec4<f32>(vsum, 0.0);
}
