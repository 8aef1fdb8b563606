#!/usr/bin/env python3
"""A minimal Foxglove WebSocket client (foxglove.sdk.v1) for tools/live-view-late.sh,
standard library only, loopback only. Modes:

  read  ADDR SECONDS   subscribe to every channel and read; prints one JSON line of
                       counts and /rsi/state IPOC gaps at the end
  stall ADDR SECONDS   subscribe to every channel with a 4 KiB receive buffer and
                       never read again
  churn ADDR SECONDS   connect, subscribe, read 100 frames, reset the connection
                       (no close frame), again, until SECONDS passed
"""
import base64, json, os, socket, struct, sys, time


def connect(addr, rcvbuf=None):
    host, port = addr.rsplit(":", 1)
    if host not in ("127.0.0.1", "localhost", "[::1]"):
        sys.exit(f"foxglove_client: {addr}: loopback only")
    s = socket.socket(socket.AF_INET6 if host.startswith("[") else socket.AF_INET)
    if rcvbuf:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.settimeout(30)
    s.connect((host.strip("[]"), int(port)))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET / HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
               "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = s.recv(1)
        if not chunk:
            sys.exit("foxglove_client: closed during the handshake")
        head += chunk
    if b" 101 " not in head.split(b"\r\n", 1)[0]:
        sys.exit(f"foxglove_client: handshake refused: {head[:200]!r}")
    return s


def recv_exact(s, n):
    buf = b""
    while len(buf) < n:
        chunk = s.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("closed")
        buf += chunk
    return buf


def frame(s):
    b0, b1 = recv_exact(s, 2)
    n = b1 & 0x7F
    if n == 126:
        n = struct.unpack(">H", recv_exact(s, 2))[0]
    elif n == 127:
        n = struct.unpack(">Q", recv_exact(s, 8))[0]
    return b0 & 0x0F, recv_exact(s, n)


def send(s, opcode, payload):
    mask = os.urandom(4)
    n = len(payload)
    head = bytes([0x80 | opcode])
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 65536:
        head += bytes([0x80 | 126]) + struct.pack(">H", n)
    else:
        head += bytes([0x80 | 127]) + struct.pack(">Q", n)
    s.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))


def subscribe(s):
    """Reads control frames until the channels are advertised; subscribes to all."""
    channels = {}
    for _ in range(100):
        op, data = frame(s)
        if op == 1:
            msg = json.loads(data)
            if msg.get("op") == "advertise":
                for ch in msg["channels"]:
                    channels[ch["id"]] = ch["topic"]
                if len(channels) >= 6:
                    break
        elif op == 9:
            send(s, 10, data)
    subs = {i + 1: t for i, t in enumerate(channels.values())}
    send(s, 1, json.dumps({"op": "subscribe", "subscriptions": [
        {"id": i + 1, "channelId": c} for i, c in enumerate(channels)]}).encode())
    return subs


def main():
    mode, addr, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    end = time.monotonic() + seconds
    if mode == "stall":
        s = connect(addr, rcvbuf=4096)
        subscribe(s)
        while time.monotonic() < end:
            time.sleep(0.5)
        return
    if mode == "churn":
        rounds = 0
        while time.monotonic() < end:
            try:
                s = connect(addr)
                subscribe(s)
                for _ in range(100):
                    frame(s)
            except OSError:  # the gateway stopped first
                break
            s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            s.close()
            rounds += 1
            time.sleep(0.2)
        print(json.dumps({"churn_rounds": rounds}))
        return
    s = connect(addr)
    subs = subscribe(s)
    counts, ipocs = {}, []
    s.settimeout(2)
    while time.monotonic() < end:
        try:
            op, data = frame(s)
        except (socket.timeout, ConnectionError):
            break
        if op == 2 and data[:1] == b"\x01":
            sub = struct.unpack("<I", data[1:5])[0]
            topic = subs.get(sub, "?")
            counts[topic] = counts.get(topic, 0) + 1
            if topic == "/rsi/state":
                ipocs.append(json.loads(data[13:])["ipoc"])
        elif op == 9:
            send(s, 10, data)
        elif op == 8:
            break
    steps = sorted({b - a for a, b in zip(ipocs, ipocs[1:])})
    print(json.dumps({"counts": counts, "ipoc_steps": steps[:5]}))


if __name__ == "__main__":
    main()
