"""OpenIGTLink clients for medrob's serve tests, on pyigtl's message codec.

    igtl_client.py receive PORT [--target DEVICE X Y Z] [--stop-after S] [--pivot DEVICE FROM TO]
        connect, send STRING "start", read every message until the server closes (or
        --stop-after seconds, then STRING "stop"); a JSON summary on stdout: per device
        the type, count, first/last timestamps, the largest timestamp gap, the last matrix,
        and for images their size; every message's CRC checked. --pivot: a pivot
        calibration (least squares) of DEVICE's poses stamped in [FROM, TO] s.
    igtl_client.py reach PORT ROBOT CHANNEL DX DY DZ
        start, take ROBOT's first `<Robot>ToolToRoom` pose, send a POINT to input CHANNEL
        at that position + (DX, DY, DZ) mm, read until the end; the target and the last pose.
    igtl_client.py hostile PORT
        bad traffic on separate connections (wrong CRC, a 4 GB body, an unknown type, half a
        message, a burst of 100 connects), then a good client that must still be served.
    igtl_client.py load PORT CLIENTS HZ SECONDS
        CLIENTS connections, each sending a TRANSFORM target at HZ and reading everything;
        a JSON summary per client of messages received and timestamp gaps.
"""
import json
import socket
import struct
import sys
import threading
import time

import numpy as np
import pyigtl
from pyigtl.messages import CRC64, MessageBase

HEADER = MessageBase.IGTL_HEADER_SIZE


def read_exact(sock, n):
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            return None
        data += chunk
    return data


def read_message(sock):
    """One message: (header fields, body, decoded pyigtl message or None)."""
    head = read_exact(sock, HEADER)
    if head is None:
        return None
    fields = MessageBase.parse_header(head)
    body = read_exact(sock, fields["body_size"])
    if body is None:
        return None
    if CRC64(body) != struct.unpack(">Q", head[50:58])[0]:
        raise ValueError("wrong CRC from the server on %s" % fields["device_name"])
    msg = MessageBase.create_message(fields["message_type"])
    if msg:
        msg.unpack(fields, body)
    return fields, body, msg


def string(text, device="medrob-test"):
    return pyigtl.StringMessage(text, device_name=device).pack()


def transform(device, xyz_mm):
    m = np.eye(4)
    m[:3, 3] = xyz_mm
    return pyigtl.TransformMessage(m, device_name=device).pack()


def pivot(matrices):
    """Least-squares pivot calibration: R_i p + t_i = q for all poses; p, q and the RMS of
    the residual norms (mm)."""
    a = np.zeros((3 * len(matrices), 6))
    b = np.zeros(3 * len(matrices))
    for i, m in enumerate(matrices):
        m = np.asarray(m)
        a[3 * i:3 * i + 3, :3] = m[:3, :3]
        a[3 * i:3 * i + 3, 3:] = -np.eye(3)
        b[3 * i:3 * i + 3] = -m[:3, 3]
    x = np.linalg.lstsq(a, b, rcond=None)[0]
    r = (a @ x - b).reshape(-1, 3)
    return {"poses": len(matrices), "tip_mm": x[:3].tolist(), "pivot_mm": x[3:].tolist(),
            "rms_residual_mm": float(np.sqrt(np.mean(np.sum(r * r, axis=1))))}


def receive(port, target=None, stop_after=None, pivot_of=None):
    sock = socket.create_connection(("127.0.0.1", port), timeout=60)
    sock.sendall(string("start"))
    if target:
        sock.sendall(transform(target[0], [float(x) for x in target[1:4]]))
    devices = {}
    t0 = time.time()
    stopped = False
    kept = []
    sock.settimeout(1.0)
    while True:
        if stop_after is not None and not stopped and time.time() - t0 > stop_after:
            sock.sendall(string("stop"))
            stopped = True
        try:
            got = read_message(sock)
        except socket.timeout:
            continue
        if got is None:
            break
        fields, _, msg = got
        d = devices.setdefault(fields["device_name"], {
            "type": fields["message_type"], "count": 0, "first_s": None, "last_s": None,
            "max_gap_s": 0.0, "version": fields["header_version"]})
        ts = fields["timestamp"]
        if d["last_s"] is not None:
            d["max_gap_s"] = max(d["max_gap_s"], ts - d["last_s"])
        else:
            d["first_s"] = ts
        d["last_s"] = ts
        d["count"] += 1
        if isinstance(msg, pyigtl.TransformMessage):
            d["matrix"] = msg.matrix.tolist()
            if pivot_of and fields["device_name"] == pivot_of[0] and \
                    float(pivot_of[1]) <= ts <= float(pivot_of[2]):
                kept.append(msg.matrix)
        if isinstance(msg, pyigtl.ImageMessage):
            d["image_shape"] = list(msg.image.shape)
            d["image_max"] = float(np.max(msg.image))
            d["ijk_to_world"] = msg.ijk_to_world_matrix.tolist()
    out = {"devices": devices, "seconds": time.time() - t0}
    if pivot_of:
        out["pivot"] = pivot(kept)
    print(json.dumps(out))


def point(device, xyz_mm):
    return pyigtl.PointMessage(positions=[xyz_mm], names=["target"], device_name=device).pack()


def robot_poses(port, robot):
    """Starts the room and yields (header fields, 4×4 matrix) of each `<robot>ToolToRoom`
    until the server ends, with the socket to send on."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=60)
    sock.sendall(string("start"))
    name = robot + "ToolToRoom"
    while True:
        got = read_message(sock)
        if got is None:
            return
        fields, _, msg = got
        if fields["device_name"] == name:
            yield sock, fields, msg.matrix


def reach(port, robot, channel, offset):
    target, last = None, None
    for sock, _, m in robot_poses(port, robot):
        last = m.tolist()
        if target is None:
            target = [m[i, 3] + offset[i] for i in range(3)]
            sock.sendall(point(channel, target))
    print(json.dumps({"target_mm": target, "last": last}))


def retarget(port, robot, channel, after_s, xyz_mm):
    """Sends a POINT target (in the target's own frame) once the robot's pose is stamped
    after `after_s` of simulated time: the robot's position then and at the end."""
    before, before_s, last = None, None, None
    for sock, fields, m in robot_poses(port, robot):
        last = [m[i, 3] for i in range(3)]
        if before is None and fields["timestamp"] >= after_s:
            before, before_s = last, fields["timestamp"]
            sock.sendall(point(channel, xyz_mm))
    print(json.dumps({"before_mm": before, "before_s": before_s, "last_mm": last}))


def expect_closed(make, what):
    """Sends bad bytes on a fresh connection; the server must close it."""
    s = socket.create_connection(("127.0.0.1", PORT), timeout=10)
    try:
        make(s)
        s.settimeout(8)
        while True:
            data = s.recv(65536)
            if not data:
                return what + ": closed"
    except (ConnectionResetError, BrokenPipeError):
        return what + ": closed"
    except socket.timeout:
        return what + ": NOT closed"
    finally:
        s.close()


def hostile(port):
    results = []
    good = transform("nobody", [0, 0, 0])
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    results.append(expect_closed(lambda s: s.sendall(bytes(bad_crc)), "wrong CRC"))
    huge = bytearray(good[:HEADER])
    huge[42:50] = struct.pack(">Q", 4 << 30)
    results.append(expect_closed(lambda s: s.sendall(bytes(huge)), "4 GB body"))
    unknown = pyigtl.StringMessage("x", device_name="d").pack()
    unknown = unknown[:2] + b"NOSUCHTYPE\0\0" + unknown[14:]
    results.append(expect_closed(lambda s: s.sendall(unknown), "unknown type"))
    results.append(expect_closed(lambda s: s.sendall(good[:30]), "half a message"))
    burst = []
    for _ in range(100):
        try:
            burst.append(socket.create_connection(("127.0.0.1", port), timeout=5))
        except OSError:
            pass
    time.sleep(0.5)
    refused = 0
    for b in burst:
        b.settimeout(0.05)
        try:
            if not b.recv(1):
                refused += 1
        except ConnectionResetError:
            refused += 1
        except socket.timeout:
            pass
        b.close()
    time.sleep(1.2)
    # A good client after all that: it is served.
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.sendall(string("start"))
    s.settimeout(10)
    n = 0
    t0 = time.time()
    while n < 20 and time.time() - t0 < 10:
        got = read_message(s)
        if got is None:
            break
        n += 1
    s.sendall(string("stop"))
    s.close()
    print(json.dumps({"results": results, "burst_refused": refused, "good_client_messages": n}))


def load(port, clients, hz, seconds):
    out = [None] * clients
    barrier = threading.Barrier(clients)

    def one(k):
        s = socket.create_connection(("127.0.0.1", port), timeout=30)
        barrier.wait()
        if k == 0:
            s.sendall(string("start"))
        stop = threading.Event()
        sent = [0]

        def send():
            period = 1.0 / hz
            t_next = time.time()
            while not stop.is_set():
                try:
                    s.sendall(transform("load%d" % k, [k, sent[0] % 100, 0]))
                except OSError:
                    return
                sent[0] += 1
                t_next += period
                time.sleep(max(0.0, t_next - time.time()))

        th = threading.Thread(target=send, daemon=True)
        th.start()
        count, gaps, last = 0, 0.0, {}
        s.settimeout(30)
        t0 = time.time()
        delays = []
        while True:
            try:
                got = read_message(s)
            except (socket.timeout, OSError):
                break
            if got is None:
                break
            fields = got[0]
            count += 1
            name = fields["device_name"]
            ts = fields["timestamp"]
            if name in last:
                gaps = max(gaps, ts - last[name])
            last[name] = ts
            # In real time the stamp (simulated seconds since the start) is the wall time
            # since the start: what is left is the tracker's latency plus the delivery.
            delays.append(time.time() - t0 - ts)
            if k == 0 and time.time() - t0 > seconds and not stop.is_set():
                stop.set()
                s.sendall(string("stop"))
        stop.set()
        d = np.sort(np.asarray(delays)) - (min(delays) if delays else 0.0)
        out[k] = {"received": count, "sent": sent[0], "max_gap_s": gaps, "seconds": time.time() - t0,
                  "rate_hz": count / max(1e-9, time.time() - t0),
                  "delay_ms_p50": float(np.percentile(d, 50) * 1e3) if len(d) else None,
                  "delay_ms_p95": float(np.percentile(d, 95) * 1e3) if len(d) else None,
                  "delay_ms_max": float(d[-1] * 1e3) if len(d) else None}

    threads = [threading.Thread(target=one, args=(k,)) for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print(json.dumps({"clients": out}))


if __name__ == "__main__":
    mode, PORT = sys.argv[1], int(sys.argv[2])
    if mode == "receive":
        args = sys.argv[3:]
        target = None
        stop_after = None
        if "--target" in args:
            i = args.index("--target")
            target = args[i + 1:i + 5]
        if "--stop-after" in args:
            stop_after = float(args[args.index("--stop-after") + 1])
        pivot_of = None
        if "--pivot" in args:
            i = args.index("--pivot")
            pivot_of = args[i + 1:i + 4]
        receive(PORT, target, stop_after, pivot_of)
    elif mode == "reach":
        reach(PORT, sys.argv[3], sys.argv[4], [float(x) for x in sys.argv[5:8]])
    elif mode == "retarget":
        retarget(PORT, sys.argv[3], sys.argv[4], float(sys.argv[5]),
                 [float(x) for x in sys.argv[6:9]])
    elif mode == "hostile":
        hostile(PORT)
    elif mode == "load":
        load(PORT, int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]))
