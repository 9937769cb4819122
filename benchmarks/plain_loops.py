"""The references of benchmarks/bench_decisions.py: the plain synchronous numpy loop of the DES's
work, and the same work written as tight as we could (the tight loop). Run from the timing
tree's checkout only; bench_decisions.py imports them."""

from __future__ import annotations

import math


def _downlink():
    """(area_covered_km2, associate, connection_scores, coverage_grid) of the tree timed: in
    ``models.downlink``, or ``models.channel`` in a tree before the rename."""
    try:
        from uavbs_des.models import downlink as d
    except ImportError:
        from uavbs_des.models import channel as d
    return d.area_covered_km2, d.associate, d.connection_scores, d.coverage_grid


def plain_loop(scenario) -> dict:
    """The same work as a synchronous loop; returns the decisions made."""
    import numpy as np

    area_covered_km2, associate, connection_scores, coverage_grid = _downlink()
    from uavbs_des.models.energy import propulsion_power
    from uavbs_des.models.initial_layout import initial_devices, start_positions
    from uavbs_des.models.metrics import connected_fraction, jain_fairness
    from uavbs_des.models.policy import ACTION_UNIT
    from uavbs_des.models.reward import dqlsi_reward
    from uavbs_des.models.streams import stream
    from uavbs_des.run import make_policies

    s, seed = scenario, scenario["seed"]
    radio, rotor = s.params.radio, s.params.energy
    p_move, p_hover = float(propulsion_power(s["uavs.speed_mps"], rotor)), float(propulsion_power(0.0, rotor))
    n = s["uavs.count"]
    lower = np.array([0.0, 0.0, s["uavs.altitude_min_m"]])
    upper = np.array([s["area.width_m"], s["area.height_m"], s["uavs.altitude_max_m"]])
    size = upper[:2]
    static_xy, mobile_xy = initial_devices(s.params, seed)
    policies = make_policies(s, seed)
    grid, cell_km2 = coverage_grid(s["area.width_m"], s["area.height_m"], s["metrics.area_cell_m"])
    sample_every = max(1, round(s["metrics.sample_period_s"] / s["uavs.decision_period_s"]))
    samples = []
    decisions = 0
    episodes = s["learning.episodes"] + s["learning.eval_episodes"]
    for ep in range(episodes):
        rng = stream(seed, "plain", ep)
        for p in policies:
            p.begin_episode(ep, ep < s["learning.episodes"])
        xyz = start_positions(s.params)
        mob = mobile_xy.copy()
        vel = np.zeros_like(mob)
        battery = np.full(n, s["uavs.battery_j"])
        alive = np.ones(n, dtype=bool)
        prev_e = np.zeros(n)
        devices = np.concatenate([static_xy, mob])
        scores = connection_scores(associate(devices, xyz, radio), n)
        obs = [_obs(j, 0, xyz, alive, scores) for j in range(n)]
        prev_total = [o.local_total for o in obs]
        for step in range(s["learning.max_steps"]):
            if not alive.any():
                break
            actions = [policies[j].act(obs[j]) if alive[j] else 6 for j in range(n)]
            energy = np.zeros(n)
            for j in np.flatnonzero(alive):
                unit = ACTION_UNIT[actions[j]]
                target = np.clip(
                    xyz[j] + unit * (s["uavs.vertical_step_m"] if unit[2] else s["uavs.step_m"]), lower, upper
                )
                t_fly = math.dist(target, xyz[j]) / s["uavs.speed_mps"]
                energy[j] = p_move * t_fly + p_hover * (s["uavs.decision_period_s"] - t_fly)
                xyz[j] = target
            battery -= energy
            alive &= battery > 0
            # Random walk: a new heading every leg_s steps, reflected at the border.
            if step % int(s["devices.leg_s"]) == 0:
                speed = rng.uniform(s["devices.speed_min_mps"], s["devices.speed_max_mps"], len(mob))
                theta = rng.uniform(0, 2 * np.pi, len(mob))
                vel = np.column_stack([speed * np.cos(theta), speed * np.sin(theta)])
            mob = mob + vel
            out = (mob < 0) | (mob > size)
            vel[out] = -vel[out]
            mob = np.clip(mob, 0, size)
            devices = np.concatenate([static_xy, mob])
            serving = associate(devices, xyz[alive], radio)
            scores = connection_scores(serving, n)
            if step % sample_every == 0:  # the monitor's network sample
                area = area_covered_km2(grid, cell_km2, xyz[alive], radio)
                samples.append((connected_fraction(serving), jain_fairness(scores), area))
            full = np.zeros(n, dtype=np.int64)
            full[np.flatnonzero(alive)] = scores[: alive.sum()]
            for j in np.flatnonzero(alive):
                nxt = _obs(j, step + 1, xyz, alive, full)
                r = dqlsi_reward(
                    full[j], obs[j].score, nxt.local_total, prev_total[j], energy[j], prev_e[j] or energy[j]
                )
                policies[j].learn(obs[j], actions[j], r, nxt)
                obs[j], prev_total[j] = nxt, nxt.local_total
                decisions += 1
            prev_e = energy
    return {"decisions": decisions, "events": 0, "q_states": sum(len(p.q) for p in policies), "setup_cpu_s": 0.0}


def _obs(j, step, xyz, alive, scores):
    import numpy as np

    from uavbs_des.models.policy import Observation

    d = np.sqrt(((xyz - xyz[j]) ** 2).sum(axis=1))
    d[~alive] = np.nan
    others = np.arange(len(xyz)) != j
    held = np.where(alive, scores, np.nan)[others].astype(float)
    return Observation(
        j,
        float(step),
        step,
        xyz[j].copy(),
        d[others],
        int(scores[j]),
        held,
        np.zeros(len(held)),
        0.0,
        0.0,
        float(scores[j] + np.nansum(held)),
    )


def tight_loop(scenario) -> dict:
    """The plain loop's work, written as tight as we could: the same models' calls (policies,
    association every step, network samples), scalar Python for the UAVs, numpy for the
    devices; what a synchronous loop with no event machinery at all costs."""
    import numpy as np

    area_covered_km2, associate, connection_scores, coverage_grid = _downlink()
    from uavbs_des.models.energy import propulsion_power
    from uavbs_des.models.initial_layout import initial_devices, start_positions
    from uavbs_des.models.metrics import connected_fraction, jain_fairness
    from uavbs_des.models.policy import ACTION_UNIT, Observation
    from uavbs_des.models.reward import dqlsi_reward
    from uavbs_des.models.streams import stream
    from uavbs_des.run import make_policies

    s, seed = scenario, scenario["seed"]
    radio, rotor = s.params.radio, s.params.energy
    p_move, p_hover = float(propulsion_power(s["uavs.speed_mps"], rotor)), float(propulsion_power(0.0, rotor))
    n = s["uavs.count"]
    lower = [0.0, 0.0, s["uavs.altitude_min_m"]]
    upper = [s["area.width_m"], s["area.height_m"], s["uavs.altitude_max_m"]]
    size = np.array(upper[:2])
    step_h, step_v, speed = s["uavs.step_m"], s["uavs.vertical_step_m"], s["uavs.speed_mps"]
    period, leg = s["uavs.decision_period_s"], int(s["devices.leg_s"])
    static_xy, mobile_xy = initial_devices(s.params, seed)
    policies = make_policies(s, seed)
    grid, cell_km2 = coverage_grid(s["area.width_m"], s["area.height_m"], s["metrics.area_cell_m"])
    sample_every = max(1, round(s["metrics.sample_period_s"] / s["uavs.decision_period_s"]))
    units = ACTION_UNIT.tolist()
    others = [[k for k in range(n) if k != j] for j in range(n)]
    no_ages = np.zeros(n - 1)

    def observe(j, step, xyz, alive, scores):
        (x, y, h), dist, held, total = xyz[j], [], [], float(scores[j])
        for k in others[j]:
            if alive[k]:
                xk, yk, hk = xyz[k]
                dist.append(math.sqrt((xk - x) ** 2 + (yk - y) ** 2 + (hk - h) ** 2))
                held.append(float(scores[k]))
                total += scores[k]
            else:
                dist.append(math.nan)
                held.append(math.nan)
        return Observation(
            j, float(step), step, np.array(xyz[j]), np.array(dist), scores[j], np.array(held), no_ages, 0.0, 0.0, total
        )

    decisions = 0
    n_static = len(static_xy)
    for ep in range(s["learning.episodes"] + s["learning.eval_episodes"]):
        rng = stream(seed, "plain", ep)
        for p in policies:
            p.begin_episode(ep, ep < s["learning.episodes"])
        xyz = start_positions(s.params).tolist()
        mob, vel = mobile_xy.copy(), np.zeros_like(mobile_xy)
        battery, alive, prev_e = [s["uavs.battery_j"]] * n, [True] * n, [0.0] * n
        devices = np.concatenate([static_xy, mob])
        scores = connection_scores(associate(devices, np.array(xyz), radio), n).tolist()
        obs = [observe(j, 0, xyz, alive, scores) for j in range(n)]
        for step in range(s["learning.max_steps"]):
            live = [j for j in range(n) if alive[j]]
            if not live:
                break
            actions = {j: policies[j].act(obs[j]) for j in live}
            energy = [0.0] * n
            for j, a in actions.items():
                unit, here = units[a], xyz[j]
                d = step_v if unit[2] else step_h
                target = [min(max(here[i] + unit[i] * d, lower[i]), upper[i]) for i in range(3)]
                t_fly = math.dist(target, here) / speed
                energy[j] = p_move * t_fly + p_hover * (period - t_fly)
                xyz[j] = target
                battery[j] -= energy[j]
                alive[j] = battery[j] > 0
            if step % leg == 0:
                v = rng.uniform(s["devices.speed_min_mps"], s["devices.speed_max_mps"], len(mob))
                theta = rng.uniform(0, 2 * np.pi, len(mob))
                vel = np.column_stack([v * np.cos(theta), v * np.sin(theta)])
            mob += vel
            out = (mob < 0) | (mob > size)
            vel[out] = -vel[out]
            np.clip(mob, 0, size, out=mob)
            devices[n_static:] = mob
            live = [j for j in range(n) if alive[j]]
            live_xyz = np.array([xyz[j] for j in live]).reshape(-1, 3)
            serving = associate(devices, live_xyz, radio)
            counts = connection_scores(serving, len(live)).tolist()
            full = [0] * n
            for i, j in enumerate(live):
                full[j] = counts[i]
            if step % sample_every == 0:  # the network sample
                (
                    connected_fraction(serving),
                    jain_fairness(np.array(counts)),
                    area_covered_km2(grid, cell_km2, live_xyz, radio),
                )
            for j in live:
                nxt = observe(j, step + 1, xyz, alive, full)
                r = dqlsi_reward(
                    full[j], obs[j].score, nxt.local_total, obs[j].local_total, energy[j], prev_e[j] or energy[j]
                )
                policies[j].learn(obs[j], actions[j], r, nxt)
                obs[j] = nxt
                decisions += 1
            prev_e = energy
    return {"decisions": decisions, "events": 0, "q_states": sum(len(p.q) for p in policies), "setup_cpu_s": 0.0}
