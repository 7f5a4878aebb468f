// Stage `control` (one invocation each): the clock between the time-step reduction and the
// leapfrog, and the record after the probes, so that a batch of steps runs on the device
// without the host: dt comes from the CFL reduction there (or as the host wrote it), the
// time advances in two floats, each step's counters go to its record, and the batch stops
// itself when the time reaches `until`, the health check flags a particle, or the image
// buffer overflows: the workgroup counts of every later dispatch (indirect, from `args`)
// become zero, so the steps recorded past a stop launch nothing.

const NO_BOUND: u32 = 0x7f7fffffu; // f32::MAX, the reduction's start value

// The indirect dispatch sizes of the step's kernels (three counts each), in a bind group of
// their own: a buffer a dispatch reads its size from cannot be bound to it for writing.
@group(1) @binding(0) var<storage, read_write> args: array<u32>;

fn halted() -> bool {
    return C.halt != HALT_RUN;
}

fn stop(why: u32) {
    C.halt = why;
    for (var i = 0u; i < arrayLength(&args); i++) {
        args[i] = 0u;
    }
}

@compute @workgroup_size(1)
fn clock() {
    if (halted()) { return; }
    var dt = C.dt;
    if (C.device_dt == 1u) {
        let bits = atomicLoad(&C.counters[COUNTER_DT_BITS]);
        if (bits == NO_BOUND) {
            dt = C.nominal_dt;
        } else {
            dt = C.cfl * bitcast<f32>(bits);
        }
        if (!(dt > C.min_dt)) {
            // Collapsed (or NaN): the step is not taken; the host names the value.
            C.collapsed = dt;
            stop(HALT_COLLAPSED);
            return;
        }
    }
    C.dt = dt;
    if (C.first == 1u) {
        C.kick = 0.5 * dt;
    } else {
        C.kick = 0.5 * (C.dt_prev + dt);
    }
    atomicStore(&C.counters[COUNTER_DT_BITS], NO_BOUND);
    atomicStore(&C.counters[COUNTER_IMAGES], 0u);
    atomicStore(&C.counters[COUNTER_OVERFLOW], 0u);
    if (C.motion_kind != MOTION_NONE) {
        // The moving wall at t + dt, and its velocity at t + dt/2, from the time since the
        // batch's start (small, so float32 holds it to its last bits).
        let since = (C.t_hi - C.t0_hi) + (C.t_lo - C.t0_lo);
        var next = wall_at(since + dt);
        next.w = wall_at(since + 0.5 * dt).y;
        C.wall[1] = next;
    }
}

const PI: f32 = 3.14159265358979;

// The moving wall at t0 + tau: (displacement, velocity, acceleration, 0) along +axis, as
// `Motion::displacement` and `velocity` in motion.rs, from the constants the host anchored
// at t0 (`Clock::motion`); the acceleration is the velocity's derivative.
fn wall_at(tau: f32) -> vec4<f32> {
    let m = C.motion;
    var x = 0.0;
    var v = 0.0;
    var acc = 0.0;
    switch C.motion_kind {
        case MOTION_CONSTANT: {
            // Constant velocity V after a raised-cosine ramp: (V, t0 - start, ramp, 0).
            let s = m.y + tau;
            if (s >= 0.0 && s < m.z) {
                let w = PI * s / m.z;
                let hs = sin(0.5 * w);
                v = m.x * hs * hs;
                x = 0.5 * m.x * (s - m.z / PI * sin(w));
                acc = 0.5 * m.x * PI / m.z * sin(w);
            } else if (s >= 0.0) {
                v = m.x;
                x = m.x * (s - 0.5 * m.z);
            }
        }
        case MOTION_SINE: {
            // A sin(omega t + phase): (A, omega, omega t0 + phase mod 2 pi, x(t0)); the
            // displacement's change is 2 A / omega sin(theta0 + omega tau / 2) sin(omega tau
            // / 2), without the cancellation of a difference of cosines.
            let th = m.z + m.y * tau;
            v = m.x * sin(th);
            acc = m.x * m.y * cos(th);
            let hw = 0.5 * m.y * tau;
            x = m.w + 2.0 * m.x / m.y * sin(m.z + hw) * sin(hw);
        }
        case MOTION_TABLE: {
            // A piecewise-linear velocity table, rows (time, velocity, displacement, 0) in
            // face_table from row `first`: (first, rows, 0, 0) as u32 bits.
            let first = bitcast<u32>(m.x);
            let rows = bitcast<u32>(m.y);
            let t = C.t0_hi + (C.t0_lo + tau);
            let head = face_table[first];
            let tail = face_table[first + rows - 1u];
            if (t >= tail.x) {
                v = tail.y;
                x = tail.z + tail.y * (t - tail.x);
            } else if (t >= head.x) {
                // rows lo and hi with time(lo) <= t < time(hi), hi = lo + 1.
                var lo = 0u;
                var hi = rows - 1u;
                while (hi - lo > 1u) {
                    let mid = (lo + hi) / 2u;
                    if (face_table[first + mid].x <= t) { lo = mid; } else { hi = mid; }
                }
                let a = face_table[first + lo];
                let b = face_table[first + hi];
                if (b.x > a.x) { acc = (b.y - a.y) / (b.x - a.x); }
                v = a.y + acc * (t - a.x);
                x = a.z + 0.5 * (a.y + v) * (t - a.x);
            }
        }
        default: {}
    }
    return C.motion_sign * vec4<f32>(x, v, acc, 0.0);
}

// t += dt in two floats (Knuth's two-sum, then renormalised): the time keeps ~1e-14 of
// relative precision over any number of steps.
fn advance_time(dt: f32) {
    let s = C.t_hi + dt;
    let bb = s - C.t_hi;
    let err = (C.t_hi - (s - bb)) + (dt - bb);
    let lo = C.t_lo + err;
    let hi = s + lo;
    C.t_lo = lo - (hi - s);
    C.t_hi = hi;
}

fn reached_until() -> bool {
    return C.t_hi > C.until_hi || (C.t_hi == C.until_hi && C.t_lo >= C.until_lo);
}

@compute @workgroup_size(1)
fn record() {
    if (halted()) { return; }
    let s = C.step;
    let flags = atomicLoad(&C.counters[COUNTER_FLAGS]);
    let overflow = atomicLoad(&C.counters[COUNTER_OVERFLOW]);
    C.history[2u * s] = vec4<u32>(bitcast<u32>(C.dt), atomicLoad(&C.counters[COUNTER_PAIRS]), flags,
                                  atomicLoad(&C.counters[COUNTER_FIRST_BAD]));
    C.history[2u * s + 1u] = vec4<u32>(atomicLoad(&C.counters[COUNTER_IMAGES]), overflow, 1u, 0u);
    atomicStore(&C.counters[COUNTER_PAIRS], 0u);
    atomicStore(&C.counters[COUNTER_FLAGS], 0u);
    atomicStore(&C.counters[COUNTER_FIRST_BAD], 0xffffffffu);
    advance_time(C.dt);
    C.wall[0] = C.wall[1];
    C.dt_prev = C.dt;
    C.first = 0u;
    C.step = s + 1u;
    let full = 2u * (s + 2u) > arrayLength(&C.history);
    if (flags != 0u || overflow != 0u || full || (C.device_dt == 1u && reached_until())) {
        stop(HALT_STOPPED);
    }
}
