// Stage `density` (summation, Eq. 63): each fluid particle's density from its neighbours'
// masses, rho_a = m_a W(0) + sum_b m_b W(r_ab) (fluid, boundary particles and images), the
// same sum as SphSolver::summation_density on the CPU.
//
// float32 done right: at 1 Pa in air rho/rho0 - 1 is 7e-6, below what a float32 sum of
// terms of size rho0/30 resolves (6e-8 rho0 per rounding, at random as particles move).
// So the sum is taken as a change since t = 0: rho_a - rho0 = R_a + sum_b m_b (W(r_ab) -
// W(X_ab)), with X_ab the pair's separation at t = 0 and R_a the f64 setup's summed
// density at t = 0 less rho0. X_ab = (o_a - o_b) + (d0_a - d0_b) from the origins and the
// displacements at t = 0 (the f64 positions' rounding residuals; images mirrored about the
// rest plane), and r_ab = X_ab + D_ab with D_ab = (d_a - d0_a) - (d_b - d0_b). Each
// difference comes from the separations' difference, small and exact, |r| - |X| =
// (2 X.D + D.D) / (|r| + |X|), through a two-point Gauss rule on W'; past 4e-3 h the plain
// difference W(|r|) - W(|X|) is as accurate.
//
// A rest pair (|X| < support) that has moved out of the 3^D cells around a is not visited
// (a flow, not sound): then its W(X) is missing from the sum. The count of rest pairs
// visited, against the count at t = 0, tells; the visited pairs' sum of W(X) against the
// sum at t = 0 gives what is missing.
//
// The naive formulation sums absolute densities.

// An item's displacement at t = 0 (rest[2i + 1]; an image's mirrored, the planes at rest).
fn initial_disp(i: u32) -> vec3<f32> {
    if (i < P.n) { return rest[2u * i + 1u].xyz; }
    let img = images[i - P.n];
    var d0 = rest[2u * img.x + 1u].xyz;
    for (var k = 0u; k < P.n_mirrors; k++) {
        if ((img.y & (1u << k)) != 0u) {
            let d = axis_of(k);
            d0[d] = -d0[d];
        }
    }
    return d0;
}

// W(s1) - W(s0) for separations r0 and r0 + dd, |r0| = s0, |r0 + dd| = s1.
fn kernel_change(s0: f32, s1: f32, r0: vec3<f32>, dd: vec3<f32>) -> f32 {
    let both = s0 + s1;
    if (both == 0.0) { return 0.0; }
    let ds = (2.0 * dot(r0, dd) + dot(dd, dd)) / both;
    if (abs(ds) < 4e-3 * P.h) {
        let mid = 0.5 * both;
        let half = 0.5 * ds;
        let g = half * 0.5773502691896258;
        return half * (kernel_derivative(mid - g) + kernel_derivative(mid + g));
    }
    return kernel_value(s1) - kernel_value(s0);
}

@compute @workgroup_size(WG)
fn density(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
           @builtin(local_invocation_id) lid: vec3<u32>) {
    let a = flat_index(wg, nwg, lid);
    if (a >= P.n_fluid) { return; }
    let A = item(a);
    let d0a = initial_disp(a);
    var total = A.mass * kernel_value(0.0); // naive: the sum itself
    var change = 0.0;                       // sum m_b (W(r) - W(r0))
    var found = 0.0;                        // sum m_b W(r0) over rest pairs visited
    var count = 0u;
    let xa = absolute(A.origin, A.disp);
    var near = neighbours(xa);
    loop {
        let b = next_neighbour(&near);
        if (b == NO_NEIGHBOUR) { break; }
        if (b == a) { continue; }
        let B = item(b);
        if (P.naive == 1u) {
            let dist = length(absolute(A.origin, A.disp) - absolute(B.origin, B.disp));
            if (dist < P.support) { total += B.mass * kernel_value(dist); }
            continue;
        }
        let d0b = initial_disp(b);
        let r0 = (A.origin - B.origin) + (d0a - d0b);
        let dd = (A.disp - d0a) - (B.disp - d0b);
        let s0 = length(r0);
        let s1 = length(r0 + dd);
        if (s0 >= P.support && s1 >= P.support) { continue; }
        change += B.mass * kernel_change(s0, s1, r0, dd);
        if (s0 < P.support) {
            found += B.mass * kernel_value(s0);
            count += 1u;
        }
    }
    if (P.rest_setup == 1u) {
        rest[2u * a] = vec4<f32>(rest[2u * a].x, found, f32(count), 0.0);
        return;
    }
    if (P.naive == 1u) {
        thermo[a].z = total - medium(A.medium).rho_ref;
        return;
    }
    let r = rest[2u * a];
    var rho_s = r.x + change;
    if (f32(count) != r.z) {
        rho_s += found - r.y;
    }
    thermo[a].z = rho_s;
}
