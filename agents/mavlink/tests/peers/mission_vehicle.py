#!/usr/bin/env python3
"""The vehicle side of the MAVLink mission upload, on pymavlink: an independent peer for
vigna-mavlink's tests (nothing of vigna in it).

It listens on --listen (e.g. udpin:127.0.0.1:PORT), prints "ready", waits for MISSION_COUNT,
asks for every item with MISSION_REQUEST_INT (asking again after 1.5 s of silence, as the
protocol says), answers MISSION_ACK and writes what it received to --out as JSON:
{"counts_seen": N, "from": [sys, comp], "items": [{seq, frame, command, params, x, y, z,
current, autocontinue}, ...]} (NaN as null).

Faults on request: --ignore-counts K ignores the first K MISSION_COUNTs (the sender must send
it again); --refuse RESULT answers the COUNT with MISSION_ACK of that MAV_MISSION_RESULT name.

With --fly-step S it then behaves as an ArduCopter flying the mission: heartbeats at 10 Hz,
COMMAND_LONG ARM_DISARM and MISSION_START acknowledged, and once started MISSION_CURRENT and
MISSION_ITEM_REACHED for items 1, 2, ... every S seconds, then LAND. --rtl-at K switches to RTL
by itself on reaching item K; --cut-at K falls silent there (the link is cut).
"""
import argparse
import json
import math
import sys
import time

from pymavlink import mavutil


def num(v):
    return None if isinstance(v, float) and math.isnan(v) else v


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--listen", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--ignore-counts", type=int, default=0)
    p.add_argument("--refuse", default=None)
    p.add_argument("--timeout", type=float, default=30.0)
    p.add_argument("--fly-step", type=float, default=None)
    p.add_argument("--rtl-at", type=int, default=None)
    p.add_argument("--cut-at", type=int, default=None)
    a = p.parse_args()
    m = mavutil.mavlink_connection(a.listen, source_system=1, source_component=1,
                                   dialect="ardupilotmega")
    print("ready", flush=True)
    deadline = time.time() + a.timeout
    counts = 0
    while True:
        if time.time() > deadline:
            sys.exit("mission_vehicle: no MISSION_COUNT")
        c = m.recv_match(type="MISSION_COUNT", blocking=True, timeout=0.5)
        if c is None:
            continue
        counts += 1
        if counts > a.ignore_counts:
            break
    peer = (c.get_srcSystem(), c.get_srcComponent())
    out = {"counts_seen": counts, "from": list(peer), "count": c.count, "items": []}
    if a.refuse:
        m.mav.mission_ack_send(peer[0], peer[1], getattr(mavutil.mavlink, a.refuse))
        json.dump(out, open(a.out, "w"))
        return
    seq = 0
    while seq < c.count:
        if time.time() > deadline:
            sys.exit(f"mission_vehicle: item {seq} never came")
        m.mav.mission_request_int_send(peer[0], peer[1], seq)
        it = m.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=1.5)
        if it is None or it.seq != seq:
            continue
        out["items"].append({
            "seq": it.seq, "frame": it.frame, "command": it.command,
            "params": [num(it.param1), num(it.param2), num(it.param3), num(it.param4)],
            "x": it.x, "y": it.y, "z": num(it.z),
            "current": it.current, "autocontinue": it.autocontinue,
        })
        seq += 1
    m.mav.mission_ack_send(peer[0], peer[1], mavutil.mavlink.MAV_MISSION_ACCEPTED)
    json.dump(out, open(a.out, "w"))
    if a.fly_step is None:
        # the ACK may be lost like any datagram: answer a repeated item with it again a moment
        end = time.time() + 0.5
        while time.time() < end:
            if m.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=0.1) is not None:
                m.mav.mission_ack_send(peer[0], peer[1], mavutil.mavlink.MAV_MISSION_ACCEPTED)
        return
    fly(m, peer, c.count, a, deadline)


def fly(m, peer, count, a, deadline):
    mav = mavutil.mavlink
    armed, started, mode, item = False, False, 0, 0
    last_hb, last_step = 0.0, 0.0
    while time.time() < deadline:
        msg = m.recv_match(blocking=True, timeout=0.02)
        now = time.time()
        if msg is not None and msg.get_type() == "MISSION_ITEM_INT":
            m.mav.mission_ack_send(peer[0], peer[1], mav.MAV_MISSION_ACCEPTED)
        if msg is not None and msg.get_type() == "COMMAND_LONG":
            if msg.command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
                armed = msg.param1 == 1.0
            elif msg.command == mav.MAV_CMD_MISSION_START and armed:
                started, mode, last_step = True, 3, now
            result = mav.MAV_RESULT_ACCEPTED if armed else mav.MAV_RESULT_DENIED
            m.mav.command_ack_send(msg.command, result)
        if a.cut_at is not None and item >= a.cut_at:
            continue
        if now - last_hb >= 0.1:
            last_hb = now
            base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
            m.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode,
                                 mav.MAV_STATE_ACTIVE)
        if started and mode == 3 and now - last_step >= a.fly_step and item < count - 1:
            last_step = now
            item += 1
            m.mav.mission_current_send(item)
            m.mav.mission_item_reached_send(item)
            if a.rtl_at is not None and item >= a.rtl_at:
                mode = 6
            elif item == count - 1:
                mode = 9
        if item == count - 1 and now - last_step > 1.0:
            return


if __name__ == "__main__":
    main()
