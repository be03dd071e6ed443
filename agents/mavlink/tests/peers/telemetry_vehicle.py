#!/usr/bin/env python3
"""A flying vehicle's telemetry and command side, on pymavlink: an independent peer for
vigna-mavlink's tests (nothing of vigna in it).

Listens on --listen (udpin:HOST:PORT), prints "ready", and once the ground station has sent
anything streams at 10 Hz what an ArduCopter in AUTO sends: HEARTBEAT, GLOBAL_POSITION_INT
(Barolo, 30 m above home), SYS_STATUS (76 %, 15.2 V). It answers COMMAND_LONG ARM_DISARM with
COMMAND_ACK ACCEPTED and shows itself armed. Faults: after --rtl-after s it switches to RTL on
its own (a failsafe); after --cut-after s it falls silent (the link is cut) and stays so until
killed or --linger s have passed.
"""
import argparse
import time

from pymavlink import mavutil


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--listen", required=True)
    p.add_argument("--rtl-after", type=float, default=1e9)
    p.add_argument("--cut-after", type=float, default=1e9)
    p.add_argument("--linger", type=float, default=30.0)
    a = p.parse_args()
    mav = mavutil.mavlink
    m = mavutil.mavlink_connection(a.listen, source_system=1, source_component=1,
                                   dialect="ardupilotmega")
    print("ready", flush=True)
    t0 = None
    armed = False
    last = 0.0
    end = time.time() + a.linger
    while time.time() < end:
        msg = m.recv_match(blocking=True, timeout=0.02)
        now = time.time()
        if msg is not None and msg.get_type() != "BAD_DATA":
            if t0 is None:
                t0 = now
            if msg.get_type() == "COMMAND_LONG" and msg.command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
                if t0 is None or now - t0 < a.cut_after:
                    armed = msg.param1 == 1.0
                    m.mav.command_ack_send(msg.command, mav.MAV_RESULT_ACCEPTED)
        if t0 is None or now - t0 >= a.cut_after or now - last < 0.1:
            continue
        last = now
        mode = 6 if now - t0 >= a.rtl_after else 3
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        m.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode,
                             mav.MAV_STATE_ACTIVE)
        boot_ms = int((now - t0) * 1000)
        m.mav.global_position_int_send(boot_ms, 446153500, 79253000, 281500, 30000, 150, -20, 5, 9000)
        m.mav.sys_status_send(0, 0, 0, 250, 15200, 1200, 76, 0, 0, 0, 0, 0, 0)


if __name__ == "__main__":
    main()
