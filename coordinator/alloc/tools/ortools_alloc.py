#!/usr/bin/env python3
"""Solve a vigna allocation instance with Google OR-Tools' routing solver, for comparison.

Reads the JSON written by `vigna_alloc::export` (`vigna bench alloc --export FILE`), rebuilds the
travel-time matrix of the headland model exactly as `HeadlandCost::path_length` computes it
(checked against the travel times the Rust side sampled into the file), and solves the
minimum-makespan vehicle routing problem:

- `--model pair` (default, the exact model): one node per (pass, allowed direction), the two
  directions of a pass in a mandatory disjunction (exactly one is visited); `--model single`:
  one node per pass, the transit between two passes the least over their directions (an
  optimistic cost), each route then re-directed exactly for its order (a two-state programme
  over the pair model's times) before it is written out;
- one depot node per vehicle (routes start and end at the vehicle's start when the instance says
  `return_to_start`, else they end at a free dummy end);
- capability: each node's vehicle variable restricted to the vehicles the allocator allows for
  the pass (what `SetAllowedVehiclesForIndex` does);
- transit = service time (pass length / vehicle speed) of the node left + travel time, per vehicle
  class (kind, speed), in milliseconds;
- a "time" dimension whose per-vehicle capacity is the vehicle's endurance (or `--horizon`, a
  route-time ceiling, when lower), with a global span cost (makespan minimisation) of
  `--span-coefficient` per millisecond on top of the arc costs (the transit times, so the total
  time is the secondary objective);
- an "energy" dimension when the instance has an energy model (pair model only);
- `--drop-penalty S`: every pass optional at S seconds (a first solution always exists; a
  solution that still drops passes is reported as "incomplete").

Each time limit (`--limits 1 10`) is a separate solve from scratch (first solution
`--first-solution`, PATH_CHEAPEST_ARC by default, then `--metaheuristic`, guided local search
by default, until the limit) and, with `--hint ROUTES.json` (our plan's routes: vehicle ids,
task ids and directions), a second solve that starts from those routes
(`ReadAssignmentFromRoutes` + `SolveFromAssignmentWithParameters`). Prints one JSON object on
stdout: the routes of every run, the makespan OR-Tools reports (from its own integer
milliseconds), the time it took to close the model and the wall time of the solve (the limit
is on OR-Tools' own clock and it may overrun it). The Rust side re-evaluates the routes with
its own cost model; this script's numbers are only reported beside.

Usage: ortools_alloc.py INSTANCE.json [--limits 1 10] [--hint ROUTES.json] [--model pair|single]
       [--first-solution NAME] [--metaheuristic NAME] [--horizon S] [--drop-penalty S]
       [--span-coefficient 100]
Exit status 3 with {"status": "ortools_missing"} when the ortools package is not installed.
"""

import argparse
import json
import math
import sys
import time


def fail(status, detail):
    print(json.dumps({"status": status, "detail": detail}))
    sys.exit(3)


try:
    import numpy as np
except ImportError as e:  # pragma: no cover - reported, not faked
    fail("numpy_missing", str(e))
try:
    import ortools
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2
except ImportError as e:  # pragma: no cover
    fail("ortools_missing", str(e))

SCALE = 1000.0  # integer milliseconds
FIRST_SOLUTION = "PATH_CHEAPEST_ARC"  # --first-solution
HORIZON = None  # --horizon, s
DROP_PENALTY = None  # --drop-penalty, s per pass left out
METAHEURISTIC = "GUIDED_LOCAL_SEARCH"  # --metaheuristic
FORBIDDEN_S = 1.0e6  # transit into a pass the class may not do, s (above every capacity)


def u_turn(r, d):
    """Vectorised `u_turn_length(r, d)` of cost.rs."""
    d = np.abs(d)
    if r <= 0.0:
        return d
    pi_turn = math.pi * r + (d - 2.0 * r)
    phi = np.arccos(np.clip((r + 0.5 * d) / (2.0 * r), -1.0, 1.0))
    omega = r * (math.pi + 4.0 * phi)
    return np.where(d >= 2.0 * r, pi_turn, omega)


class Headland:
    """The headland model of cost.rs (HeadlandCost::path_length), vectorised over targets."""

    def __init__(self, cost):
        rows = cost["inter_rows"]
        self.ax = np.array([r["end_a"]["east"] for r in rows], dtype=float)
        self.ay = np.array([r["end_a"]["north"] for r in rows], dtype=float)
        self.bx = np.array([r["end_b"]["east"] for r in rows], dtype=float)
        self.by = np.array([r["end_b"]["north"] for r in rows], dtype=float)
        dx, dy = self.bx - self.ax, self.by - self.ay
        ln = np.sqrt(dx * dx + dy * dy)
        ok = ln > 0.0
        self.ux = np.where(ok, dx / np.where(ok, ln, 1.0), 1.0)
        self.uy = np.where(ok, dy / np.where(ok, ln, 1.0), 0.0)
        self.len = np.where(ok, ln, 0.0)
        self.r_ugv = float(cost["ugv_turn_radius_m"])
        self.r_uav = float(cost["uav_turn_radius_m"])

    def locate(self, x, y, row):
        """Per stop: s along the row (clamped), distance off the centre line; row < 0 = open."""
        r = np.where(row >= 0, row, 0)
        px, py = x - self.ax[r], y - self.ay[r]
        ux, uy, ln = self.ux[r], self.uy[r], self.len[r]
        along = px * ux + py * uy
        off = np.abs(px * uy - py * ux)
        s = np.clip(along, 0.0, ln)
        beyond = np.abs(along - s)
        off = np.where(beyond > 0.0, np.sqrt(off * off + beyond * beyond), off)
        return s, off

    def lengths_from(self, kind, fx, fy, frow, tx, ty, trow, ts, toff):
        """Path lengths from one stop to every target stop (targets pre-located)."""
        radius = self.r_ugv if kind == "ugv" else self.r_uav
        straight = np.sqrt((tx - fx) ** 2 + (ty - fy) ** 2)
        tr = np.where(trow >= 0, trow, 0)
        t_open = trow < 0
        if frow < 0:
            da = np.sqrt((self.ax[tr] - fx) ** 2 + (self.ay[tr] - fy) ** 2)
            db = np.sqrt((self.bx[tr] - fx) ** 2 + (self.by[tr] - fy) ** 2)
            into = toff + np.minimum(da + ts, db + (self.len[tr] - ts))
            return np.where(t_open, straight, into)
        ps, poff = self.locate(np.array([fx]), np.array([fy]), np.array([frow]))
        ps, poff = float(ps[0]), float(poff[0])
        ux, uy, li = self.ux[frow], self.uy[frow], self.len[frow]
        ax, ay, bx, by = self.ax[frow], self.ay[frow], self.bx[frow], self.by[frow]
        # to the open
        oa = ps + np.sqrt((tx - ax) ** 2 + (ty - ay) ** 2)
        ob = (li - ps) + np.sqrt((tx - bx) ** 2 + (ty - by) ** 2)
        to_open = poff + np.minimum(oa, ob)
        # same row
        same = poff + np.abs(ps - ts) + toff

        # other rows
        def side(eix, eiy, ejx, ejy, out_sign):
            wx, wy = ejx - eix, ejy - eiy
            lateral = np.abs(wx * uy - wy * ux)
            along = (wx * ux + wy * uy) * out_sign
            return u_turn(radius, lateral) + np.abs(along)

        via_a = ps + side(ax, ay, self.ax[tr], self.ay[tr], -1.0) + ts
        via_b = (li - ps) + side(bx, by, self.bx[tr], self.by[tr], 1.0) + (self.len[tr] - ts)
        other = poff + np.minimum(via_a, via_b) + toff
        return np.where(t_open, to_open, np.where(trow == frow, same, other))


def build(inst):
    tasks, vehicles = inst["tasks"], inst["vehicles"]
    allowed = inst["allowed_vehicles"]
    h = Headland(inst["cost"])
    # nodes: (task index, reverse) for every allowed direction of an assignable task, then depots
    nodes = []
    for k, t in enumerate(tasks):
        if not allowed[k]:
            continue
        d = t.get("direction", "either")
        if d in ("forward", "either"):
            nodes.append((k, False))
        if d in ("reverse", "either"):
            nodes.append((k, True))
    ntask_nodes = len(nodes)
    nv = len(vehicles)
    n = ntask_nodes + nv

    def pt(p):
        return p["east"], p["north"]

    ex, ey, erow = np.zeros(n), np.zeros(n), np.full(n, -1, dtype=np.int64)  # entries
    ox, oy, orow = np.zeros(n), np.zeros(n), np.full(n, -1, dtype=np.int64)  # exits
    for i, (k, rev) in enumerate(nodes):
        t = tasks[k]
        a, b = pt(t["entry"]), pt(t["exit"])
        if rev:
            a, b = b, a
        ex[i], ey[i] = a
        ox[i], oy[i] = b
        erow[i] = orow[i] = t["inter_row"]
    for v, veh in enumerate(vehicles):
        i = ntask_nodes + v
        ex[i], ey[i] = pt(veh["start"])
        ox[i], oy[i] = ex[i], ey[i]
        r = veh.get("start_inter_row")
        erow[i] = orow[i] = -1 if r is None else r
    es, eoff = h.locate(ex, ey, erow)
    es = np.where(erow >= 0, es, 0.0)
    eoff = np.where(erow >= 0, eoff, 0.0)
    return h, nodes, ntask_nodes, (ex, ey, erow, es, eoff), (ox, oy, orow)


def travel_matrix(h, kind, speed, entries, exits):
    """Seconds from the exit of node i to the entry of node j (0 on the diagonal)."""
    ex, ey, erow, es, eoff = entries
    ox, oy, orow = exits
    n = len(ex)
    m = np.empty((n, n))
    for i in range(n):
        m[i] = h.lengths_from(kind, ox[i], oy[i], int(orow[i]), ex, ey, erow, es, eoff) / speed
    np.fill_diagonal(m, 0.0)
    return m


def check_samples(h, inst):
    """Largest absolute difference (s) between our rebuild and the Rust-sampled travel times."""
    worst = 0.0
    for smp in inst.get("travel_samples", []):
        veh = inst["vehicles"][smp["vehicle"]]
        f, t = smp["from"], smp["to"]
        frow = -1 if f.get("inter_row") is None else f["inter_row"]
        trow = np.array([-1 if t.get("inter_row") is None else t["inter_row"]])
        tx, ty = np.array([t["at"]["east"]]), np.array([t["at"]["north"]])
        ts, toff = h.locate(tx, ty, trow)
        ts = np.where(trow >= 0, ts, 0.0)
        toff = np.where(trow >= 0, toff, 0.0)
        length = h.lengths_from(
            veh["kind"], f["at"]["east"], f["at"]["north"], frow, tx, ty, trow, ts, toff
        )[0]
        same = (
            f["at"] == t["at"] and f.get("inter_row") == t.get("inter_row")
        )  # the allocator's a == b case
        ours = 0.0 if same else length / veh["speed_mps"]
        worst = max(worst, abs(ours - smp["time_s"]))
    return worst


def solve(inst, limits, span_coefficient, hint, model):
    t0 = time.monotonic()
    tasks, vehicles = inst["tasks"], inst["vehicles"]
    h, nodes, ntn, entries, exits = build(inst)
    err = check_samples(h, inst)
    if not err <= 1e-6:
        fail("matrix_mismatch", f"rebuilt travel times differ from the sampled ones by {err} s")
    nv = len(vehicles)
    n = ntn + nv
    ret = bool(inst["return_to_start"])
    energy = inst.get("energy")
    # vehicle classes: (kind, speed) share travel times
    classes, class_of = [], []
    for veh in vehicles:
        key = (veh["kind"], veh["speed_mps"])
        if key not in classes:
            classes.append(key)
        class_of.append(classes.index(key))
    # Is each pass's allowed set a union of whole classes? Then capability goes into the
    # classes' transit matrices instead of the vehicle variables (which slows every move).
    allowed = inst["allowed_vehicles"]
    class_ok = [{class_of[v] for v in allowed[k]} for k in range(len(tasks))]
    by_class = all(
        set(allowed[k]) == {v for v in range(nv) if class_of[v] in class_ok[k]}
        for k in range(len(tasks))
    )
    travel_s, time_mats, energy_mats = [], [], []
    for ci, (kind, speed) in enumerate(classes):
        tm = travel_matrix(h, kind, speed, entries, exits)
        if not ret:
            tm[:, ntn:] = 0.0  # free end at the depot node: no trip home
        travel_s.append(tm)
        service = np.zeros(n)
        for i, (k, _rev) in enumerate(nodes):
            service[i] = tasks[k]["length_m"] / speed
        transit = tm + service[:, None]
        np.fill_diagonal(transit, 0.0)
        if by_class:
            # capability by class: entering a pass this class may not do costs more than any
            # vehicle's capacity, so the time dimension's fast filter forbids it
            banned = np.array(
                [ci not in class_ok[k] for k, _ in nodes] + [False] * nv, dtype=bool
            )
            transit[:, banned] = FORBIDDEN_S
        if model == "single":
            transit = single_node(transit, nodes, ntn)
        time_mats.append(np.rint(transit * SCALE).astype(np.int64).tolist())
        if energy is not None and model == "pair":
            ec = energy["classes"][ci]
            work_j = np.zeros(n)
            for i, (k, rev) in enumerate(nodes):
                work_j[i] = ec["work_j"][k][1 if rev else 0]
            ej = tm * ec["transit_power_w"] + work_j[:, None]
            np.fill_diagonal(ej, 0.0)
            energy_mats.append(np.ceil(ej).astype(np.int64).tolist())
    build_s = time.monotonic() - t0
    if model == "single":
        task_ids = sorted({k for k, _ in nodes})
        snodes = [(k, None) for k in task_ids]
    else:
        snodes = nodes
    runs = []
    for limit in limits:
        for hinted in ([False, True] if hint is not None else [False]):
            run = solve_once(
                inst, snodes, len(snodes), class_of, time_mats, energy_mats, limit,
                span_coefficient, hint if hinted else None, by_class,
            )
            run["hinted"] = hinted
            run["model"] = model
            run["first_solution"] = FIRST_SOLUTION
            run["horizon_s"] = HORIZON
            run["metaheuristic"] = METAHEURISTIC
            if model == "single" and run["status"] in ("solution", "incomplete"):
                orient(run, nodes, ntn, class_of, travel_s, tasks, vehicles, ret)
            runs.append(run)
    return {
        "status": "ok",
        "ortools_version": ortools.__version__,
        "nodes": len(snodes) + nv,
        "matrix_max_abs_err_s": err,
        "build_s": build_s,
        "span_coefficient": span_coefficient,
        "runs": runs,
    }


def single_node(transit, nodes, ntn):
    """One node per pass: the transit between two passes is the least over their directions
    (an optimistic cost; `orient` then picks the directions exactly for each route's order)."""
    ids = sorted({k for k, _ in nodes})
    pos = {k: i for i, k in enumerate(ids)}
    m = len(ids)
    nn = transit.shape[0]
    n = m + (nn - ntn)
    out = np.full((n, n), np.inf)
    group = np.array([pos[k] for k, _ in nodes] + list(range(m, n)))
    for a in range(nn):
        ga = group[a]
        np.minimum.at(out[ga], group, transit[a])
    np.fill_diagonal(out, 0.0)
    return out


def orient(run, nodes, ntn, class_of, travel_s, tasks, vehicles, ret):
    """Directions of each single-model route, exact for its order (a two-state programme over
    the pair model's travel times), written into its legs."""
    index = {(k, rev): i for i, (k, rev) in enumerate(nodes)}
    by_id = {t["id"]: k for k, t in enumerate(tasks)}
    for v, r in enumerate(run["routes"]):
        legs = r["legs"]
        if not legs:
            continue
        tm = travel_s[class_of[v]]
        depot = ntn + v
        ks = [by_id[leg["task_id"]] for leg in legs]
        opts = [[(rev, index[(k, rev)]) for rev in (False, True) if (k, rev) in index] for k in ks]
        # f[node] = least travel to have done the route so far ending at that node
        f = {i: tm[depot, i] for _, i in opts[0]}
        back = [dict() for _ in ks]
        for q in range(1, len(ks)):
            g = {}
            for _, j in opts[q]:
                best = min(f, key=lambda i: f[i] + tm[i, j])
                g[j] = f[best] + tm[best, j]
                back[q][j] = best
            f = g
        last = min(f, key=lambda i: f[i] + (tm[i, depot] if ret else 0.0))
        chosen = [last]
        for q in range(len(ks) - 1, 0, -1):
            chosen.append(back[q][chosen[-1]])
        chosen.reverse()
        for leg, i in zip(legs, chosen):
            leg["direction"] = "reverse" if nodes[i][1] else "forward"


def solve_once(
    inst, nodes, ntn, class_of, time_mats, energy_mats, limit, span_coefficient, hint, by_class
):
    tasks, vehicles = inst["tasks"], inst["vehicles"]
    allowed = inst["allowed_vehicles"]
    nv = len(vehicles)
    n = ntn + nv
    depots = [ntn + v for v in range(nv)]
    manager = pywrapcp.RoutingIndexManager(n, nv, depots, depots)
    routing = pywrapcp.RoutingModel(manager)
    cbs = [routing.RegisterTransitMatrix(m) for m in time_mats]
    per_vehicle = [cbs[class_of[v]] for v in range(nv)]
    for v in range(nv):
        routing.SetArcCostEvaluatorOfVehicle(per_vehicle[v], v)
    cap = []
    for veh in vehicles:
        e = veh["endurance_s"]
        cap.append(int(min(e * SCALE, 2**62)) if e is not None and math.isfinite(e) else 2**62)
    if energy_mats:
        # with an energy model the endurance is energy, not time (as in the allocator)
        cap = [2**62] * nv
    if by_class:
        # below the forbidden transit, so that it is never feasible
        cap = [min(c, int(0.5 * FORBIDDEN_S * SCALE)) for c in cap]
    if HORIZON is not None:
        # a route-time ceiling (a restriction: any solution is one of the instance) so that the
        # first solution spreads the passes instead of chaining them on the first vehicles
        cap = [min(c, int(HORIZON * SCALE)) for c in cap]
    routing.AddDimensionWithVehicleTransitAndCapacity(per_vehicle, 0, cap, True, "time")
    tdim = routing.GetDimensionOrDie("time")
    tdim.SetGlobalSpanCostCoefficient(span_coefficient)
    if energy_mats:
        ecb = [routing.RegisterTransitMatrix(m) for m in energy_mats]
        ecap = [int(min(x, 2**62)) for x in inst["energy"]["remaining_j"]]
        routing.AddDimensionWithVehicleTransitAndCapacity(
            [ecb[class_of[v]] for v in range(nv)], 0, ecap, True, "energy"
        )
    by_task = {}
    for i, (k, _rev) in enumerate(nodes):
        by_task.setdefault(k, []).append(i)
    for k, ids in by_task.items():
        idx = [manager.NodeToIndex(i) for i in ids]
        if len(allowed[k]) < nv and not by_class:
            for ix in idx:
                # the vehicles allowed (-1: the inactive direction of the disjunction); this
                # ortools build's SetAllowedVehiclesForIndex binding rejects Python lists
                values = [int(v) for v in allowed[k]]
                routing.VehicleVar(ix).SetValues(
                    ([-1] if len(idx) > 1 or DROP_PENALTY is not None else []) + values
                )
        if DROP_PENALTY is not None:
            # optional with a penalty (both directions of a pass in one disjunction): a first
            # solution always exists, the search then inserts what it dropped
            routing.AddDisjunction(idx, int(DROP_PENALTY * SCALE))
        elif len(idx) > 1:
            routing.AddDisjunction(idx)  # mandatory: exactly one direction
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = getattr(
        routing_enums_pb2.FirstSolutionStrategy, FIRST_SOLUTION
    )
    params.local_search_metaheuristic = getattr(
        routing_enums_pb2.LocalSearchMetaheuristic, METAHEURISTIC
    )
    params.time_limit.FromMilliseconds(int(limit * 1000))
    t0 = time.monotonic()
    routing.CloseModelWithParameters(params)
    close_s = time.monotonic() - t0
    t0 = time.monotonic()
    if hint is not None:
        start = routing.ReadAssignmentFromRoutes(hint_routes(hint, nodes, tasks, vehicles), True)
        sol = None
        if start is not None:
            sol = routing.SolveFromAssignmentWithParameters(start, params)
    else:
        sol = routing.SolveWithParameters(params)
    wall = time.monotonic() - t0
    out = {
        "time_limit_s": limit,
        "solve_wall_s": wall,
        "close_s": close_s,
        "solver_status": int(routing.status()),
    }
    if sol is None:
        out["status"] = "no_solution"
        return out
    routes, makespan = [], 0
    for v in range(nv):
        idx = routing.Start(v)
        legs = []
        while not routing.IsEnd(idx):
            node = manager.IndexToNode(idx)
            if node < ntn:
                k, rev = nodes[node]
                legs.append(
                    {"task_id": tasks[k]["id"], "direction": "reverse" if rev else "forward"}
                )
            idx = sol.Value(routing.NextVar(idx))
        makespan = max(makespan, sol.Value(tdim.CumulVar(idx)))
        routes.append({"vehicle_id": vehicles[v]["id"], "legs": legs})
    # a pass is dropped when none of its nodes is visited
    visited = set()
    for r in routes:
        for leg in r["legs"]:
            visited.add(leg["task_id"])
    out["dropped"] = len({tasks[k]["id"] for k, _ in nodes} - visited)
    out["status"] = "solution" if out["dropped"] == 0 else "incomplete"
    out["objective"] = sol.ObjectiveValue()
    out["reported_makespan_s"] = makespan / SCALE
    out["routes"] = routes
    return out


def hint_routes(hint, nodes, tasks, vehicles):
    """The hint's routes (vehicle id, task ids and directions) as node lists of this model."""
    index = {}
    for i, (k, rev) in enumerate(nodes):
        index[(tasks[k]["id"], rev)] = i
        index.setdefault((tasks[k]["id"], None), i)
    by_vehicle = {r["vehicle_id"]: r["legs"] for r in hint["routes"]}
    out = []
    for veh in vehicles:
        route = []
        for leg in by_vehicle.get(veh["id"], []):
            rev = leg["direction"] == "reverse"
            i = index.get((leg["task_id"], rev), index.get((leg["task_id"], None)))
            if i is not None:
                route.append(i)
        out.append(route)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("instance")
    ap.add_argument("--limits", type=float, nargs="+", default=[1.0, 10.0])
    ap.add_argument("--span-coefficient", type=int, default=100)
    ap.add_argument("--first-solution", default=FIRST_SOLUTION)
    ap.add_argument("--hint", default=None, help="JSON routes to start from (also solved without)")
    ap.add_argument("--model", choices=["pair", "single"], default="pair")
    ap.add_argument("--horizon", type=float, default=None, help="route-time ceiling, s")
    ap.add_argument("--drop-penalty", type=float, default=None, help="passes optional at this cost, s")
    ap.add_argument("--metaheuristic", default=METAHEURISTIC)
    a = ap.parse_args()
    globals()["DROP_PENALTY"] = a.drop_penalty
    globals()["METAHEURISTIC"] = a.metaheuristic
    globals()["FIRST_SOLUTION"] = a.first_solution
    globals()["HORIZON"] = a.horizon
    with open(a.instance) as f:
        inst = json.load(f)
    if inst.get("format") != "vigna-alloc-instance/1":
        fail("bad_format", f"unknown format {inst.get('format')!r}")
    if inst.get("cost", {}).get("model", "headland") != "headland":
        fail("bad_format", "only the headland cost model is supported")
    hint = None
    if a.hint:
        with open(a.hint) as f:
            hint = json.load(f)
    print(json.dumps(solve(inst, a.limits, a.span_coefficient, hint, a.model)))


if __name__ == "__main__":
    main()
