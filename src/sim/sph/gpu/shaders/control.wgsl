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
    return C.halt != 0u;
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
        let bits = atomicLoad(&C.counters[1]);
        if (bits == NO_BOUND) {
            dt = C.nominal_dt;
        } else {
            dt = C.cfl * bitcast<f32>(bits);
        }
        if (!(dt > C.min_dt)) {
            // Collapsed (or NaN): the step is not taken; the host names the value.
            C.collapsed = dt;
            stop(2u);
            return;
        }
    }
    C.dt = dt;
    if (C.first == 1u) {
        C.kick = 0.5 * dt;
    } else {
        C.kick = 0.5 * (C.dt_prev + dt);
    }
    atomicStore(&C.counters[1], NO_BOUND);
    atomicStore(&C.counters[0], 0u);
    atomicStore(&C.counters[5], 0u);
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
    let flags = atomicLoad(&C.counters[2]);
    let overflow = atomicLoad(&C.counters[5]);
    C.history[2u * s] = vec4<u32>(bitcast<u32>(C.dt), atomicLoad(&C.counters[4]), flags,
                                  atomicLoad(&C.counters[3]));
    C.history[2u * s + 1u] = vec4<u32>(atomicLoad(&C.counters[0]), overflow, 1u, 0u);
    atomicStore(&C.counters[4], 0u);
    atomicStore(&C.counters[2], 0u);
    atomicStore(&C.counters[3], 0xffffffffu);
    advance_time(C.dt);
    C.dt_prev = C.dt;
    C.first = 0u;
    C.step = s + 1u;
    let full = 2u * (s + 2u) > arrayLength(&C.history);
    if (flags != 0u || overflow != 0u || full || (C.device_dt == 1u && reached_until())) {
        stop(1u);
    }
}
