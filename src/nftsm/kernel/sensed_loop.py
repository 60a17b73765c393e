"""The sampled loop of a sensed or planned run in compiled code: sensors, estimation, controller, plant.

:func:`nftsm.simulation.sensed.simulate_sensed` closes the loop of
:class:`nftsm.simulation.loop.SampledLoop` around :class:`~nftsm.simulation.sensed.SensedPlant`
and :class:`nftsm.Controller`. When every sensor kind of the run has a compiled form
(:class:`nftsm.sensing.sensors.CompiledSensor`) and the robot takes torques, the same loop runs
here instead, calling the same compiled functions in the same order, so the run is the same bit
for bit, without a Python call per sample:

* :func:`sample_begin` - sample ``k``'s measurement: the sensors read (``k > 0``; at ``k = 0``
  after :func:`sensors_reset`), the states checked against ``simulation.state_bound``, the
  estimation (:func:`nftsm.sensing.estimation.estimation_update`) turns the raw measurement into
  the pose and speeds the controller reads (the true ones when no sensor is chosen);
* :func:`run_samples` - samples ``first .. stop - 1``: the controller's sample
  (:func:`~nftsm.kernel.component.controller_take_sample`), its record, the controller's update
  and the plant's steps of ``simulation.dt`` with the sensors following, then the next sample's
  :func:`sample_begin`.

A tracker that plans in Python (:class:`nftsm.control.tracking.Planning`) plans between two
calls of :func:`run_samples`, at the samples where it plans: the loop stops there.

A sensor kind's noise is drawn before the run, from its own generator, in the order its readings
take it (``noise``: the draws of kind ``i`` from ``spans[i, 4]``; ``cursors[i]``: the next one).

Every function returns a status, :data:`STATUS_OK` or the reason the run stopped, with the sample,
the time or the estimation's status in ``info``.
"""

from __future__ import annotations

import math

from nftsm.jit.compile import compiled
from nftsm.jit.intrinsics import function_at
from nftsm.kernel import layout as L
from nftsm.kernel.closed_loop import measure
from nftsm.kernel.component import controller_move_on, controller_record, controller_take_sample, plant_integrate
from nftsm.kernel.kinds import loop_at
from nftsm.sensing.estimation import S_THETA, S_V, S_W, S_X, S_Y, estimation_update_at
from nftsm.sensing.estimation import STATUS_OK as ESTIMATION_OK
from nftsm.sensing.sensors import B_DRAWS, B_EVERY, READ_SIGNATURE, RESET_SIGNATURE, STEP_SIGNATURE

STATUS_OK, STATUS_UNBOUNDED, STATUS_PLANT_DIVERGED, STATUS_SINGULAR, STATUS_ESTIMATION = range(5)
"""The statuses: the samples ran; a state was NaN/Inf or beyond the bound at the start of sample
``info[I_SAMPLE]``; the plant's state went bad in a step, ending at ``info[I_TIME]``; the law met its
singularity at sample ``info[I_SAMPLE]``; the estimation refused sample ``info[I_SAMPLE]``'s reading
with its status ``info[I_DETAIL]``."""
I_SAMPLE, I_TIME, I_DETAIL = range(3)
"""Entries of ``info``."""
INFO_LENGTH = 3

sensor_reset_at = function_at(RESET_SIGNATURE)
sensor_step_at = function_at(STEP_SIGNATURE)
sensor_read_at = function_at(READ_SIGNATURE)


@compiled
def sensors_reset(sensors, spans, blocks, states, truth):
    """Every sensor at t = 0 on ``truth`` (``sensors[i]``: the addresses of kind ``i``'s ``reset, step,
    read``; ``spans[i]``: its block's and its state's start and stop, and its noise's start)."""
    for i in range(sensors.shape[0]):
        sensor_reset_at(sensors[i, 0])(blocks[spans[i, 0]:spans[i, 1]], states[spans[i, 2]:spans[i, 3]], truth)


@compiled
def sensors_step(sensors, spans, blocks, states, dt, truth):
    """Every sensor after a plant step of ``dt``, ``truth`` at its end."""
    for i in range(sensors.shape[0]):
        sensor_step_at(sensors[i, 1])(blocks[spans[i, 0]:spans[i, 1]], states[spans[i, 2]:spans[i, 3]], dt, truth)


@compiled
def sensors_read(sensors, spans, blocks, states, noise, cursors, k, t, truth, raw):
    """The raw measurement of sample ``k`` into ``raw`` (NaN where nothing was read), each kind's
    draws for a reading taken from its part of ``noise``."""
    for j in range(raw.shape[0]):
        raw[j] = math.nan
    for i in range(sensors.shape[0]):
        block = blocks[spans[i, 0]:spans[i, 1]]
        start = cursors[i]
        stop = start + int(block[B_DRAWS]) if k % int(block[B_EVERY]) == 0 else start
        sensor_read_at(sensors[i, 2])(block, states[spans[i, 2]:spans[i, 3]], k, t, truth, raw, noise[start:stop])
        cursors[i] = stop


@compiled
def _truth(plant, params, truth):
    x, y, theta, v, w = measure(plant, params)
    truth[0], truth[1], truth[2], truth[3], truth[4] = x, y, theta, v, w


@compiled
def _bounded(values, bound):
    for value in values:
        if not abs(value) <= bound:
            return False
    return True


@compiled
def sample_begin(k, sample_time, sensors, spans, blocks, states, noise, cursors, estimation, estimation_block,
                 estimation_state, plant, plant_params, work, controller_start, controller_stop, truth, raw, info):
    """Sample ``k``'s measurement and checks (the module docstring); ``sensors`` with no row: no
    sensor, the controller reads ``truth``."""
    t = k * sample_time
    if sensors.shape[0] and k > 0:
        sensors_read(sensors, spans, blocks, states, noise, cursors, k, t, truth, raw)
    bound = plant_params[L.P_STATE_BOUND]
    if not (_bounded(plant, bound) and _bounded(work[controller_start:controller_stop], bound)):
        info[I_SAMPLE] = k
        return STATUS_UNBOUNDED
    if sensors.shape[0]:
        status = estimation_update_at(estimation, t, raw, estimation_block, estimation_state)
        if status != ESTIMATION_OK:
            info[I_SAMPLE] = k
            info[I_DETAIL] = status
            return STATUS_ESTIMATION
    return STATUS_OK


@compiled
def run_samples(first, stop, last, sample_time, steps_per_sample, addresses, sensors, spans, blocks, states, noise, cursors,
                estimation, estimation_block, estimation_state, plant, plant_params, stages, scratch, params, work, queue,
                output, controller_start, controller_stop, record_rate, record, truth, raw, trace, weights, errors, commands,
                info):
    """Samples ``first .. stop - 1`` after :func:`sample_begin` of ``first`` (the module docstring),
    each recorded in row ``k`` of ``trace`` (the signals on the true pose and speeds), ``weights``
    (the controller state's first entries), ``errors`` (estimate minus truth, when sensed) and
    ``commands``; sample ``last`` is recorded and not advanced."""
    kinds = loop_at(addresses)
    dt = plant_params[L.P_DT]
    bound = plant_params[L.P_STATE_BOUND]
    sensed = sensors.shape[0] > 0
    for k in range(first, stop):
        t = k * sample_time
        if sensed:
            x, y, theta = estimation_state[S_X], estimation_state[S_Y], estimation_state[S_THETA]
            v, w = estimation_state[S_V], estimation_state[S_W]
        else:
            x, y, theta, v, w = truth[0], truth[1], truth[2], truth[3], truth[4]
        out1, out2, event = controller_take_sample(kinds, t, x, y, theta, v, w, params, work, queue, output)
        if event != 0.0:
            info[I_SAMPLE] = k
            return STATUS_SINGULAR
        controller_record(kinds, t, truth[0], truth[1], truth[2], truth[3], truth[4], params, work, record_rate, record)
        for j in range(L.N_SIGNALS):
            trace[k, j] = record[j]
        for j in range(weights.shape[1]):
            weights[k, j] = work[controller_start + j]
        commands[k, 0], commands[k, 1] = out1, out2
        if sensed:
            errors[k, 0], errors[k, 1], errors[k, 2] = x - truth[0], y - truth[1], theta - truth[2]
            errors[k, 3], errors[k, 4] = v - truth[3], w - truth[4]
        if k == last:
            return STATUS_OK
        controller_move_on(params, work)
        for i in range(steps_per_sample):
            start = t + i * dt if i else t
            index = round(start / dt)
            if abs(index * dt - start) > 1e-9 * max(dt, abs(start)):
                index = -1
            taken = plant_integrate(kinds, start, index, 1, plant, plant_params, out1, out2, stages, scratch)
            if taken < 1 or not _bounded(plant, bound):
                info[I_TIME] = start + taken * dt
                return STATUS_PLANT_DIVERGED
            _truth(plant, plant_params, truth)
            if sensed:
                sensors_step(sensors, spans, blocks, states, dt, truth)
        status = sample_begin(k + 1, sample_time, sensors, spans, blocks, states, noise, cursors, estimation, estimation_block,
                              estimation_state, plant, plant_params, work, controller_start, controller_stop, truth, raw, info)
        if status != STATUS_OK:
            return status
    return STATUS_OK


@compiled
def loop_start(sensors, spans, blocks, states, noise, cursors, estimation, estimation_block, estimation_state, plant,
               plant_params, work, controller_start, controller_stop, truth, raw, info):
    """Sample 0: the truth of the initial plant state, the sensors reset on it and read, :func:`sample_begin`."""
    _truth(plant, plant_params, truth)
    if sensors.shape[0]:
        sensors_reset(sensors, spans, blocks, states, truth)
        sensors_read(sensors, spans, blocks, states, noise, cursors, 0, 0.0, truth, raw)
    return sample_begin(0, 0.0, sensors, spans, blocks, states, noise, cursors, estimation, estimation_block, estimation_state,
                        plant, plant_params, work, controller_start, controller_stop, truth, raw, info)
