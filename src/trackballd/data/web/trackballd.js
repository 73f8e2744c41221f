// trackballd.js -- the trackballd pose stream for web pages (an ES module, no dependencies).
//
//   import { connect, applyPose } from "http://127.0.0.1:8765/trackballd.js";
//   const tb = connect("ws://127.0.0.1:8765/ws", {
//     onPose: (pose) => applyPose(pose, mesh),       // three.js Object3D
//     onStatus: (s) => console.log(s.device, s.status),
//   });
//
// A pose is {seq, t_ns, device, target, q: [w, x, y, z], t: [x, y, z]}: the rigid-body
// transform T(t) R(q) from the target's frame to the world (target 0 is the eye/camera,
// objects from 1). Quaternions are w FIRST, as everywhere in trackballd; three.js's
// Quaternion is (x, y, z, w), so applyPose reorders them. docs/web.md has the details.

export const PROTOCOL_VERSION = 1;

const MIN_BACKOFF_MS = 50;
const MAX_BACKOFF_MS = 2000;
const POSE_FRAME_BYTES = 80;

/** The /ws URL of the server that served this page (ws: or wss: like the page). */
export function defaultUrl(loc = globalThis.location) {
  const scheme = loc.protocol === "https:" ? "wss:" : "ws:";
  return `${scheme}//${loc.host}/ws`;
}

/**
 * Connect to the pose stream; reconnects with backoff (50 ms doubling to 2 s) until close().
 *
 * options: onPose(pose), onStatus({device, status, detail, t_ns}) for device liveness
 * ("connected", "stale", "lost"), onConnection("open" | "closed"), onState(state) for the
 * daemon's mode, target and scene, onError(error message), token, maxRateHz (0 = every
 * update), targets (array of target numbers, default all), format ("json" | "binary").
 */
export function connect(url, options = {}) {
  // The page's address works too: http://host:8765/ -> ws://host:8765/ws
  let u = url || defaultUrl();
  if (/^https?:/.test(u)) {
    const parsed = new URL(u);
    u = `${parsed.protocol === "https:" ? "wss:" : "ws:"}//${parsed.host}/ws`;
  }
  return new TrackballdConnection(u, options);
}

class TrackballdConnection {
  constructor(url, options) {
    this.url = url;
    this.options = options;
    this.devices = new Map(); // device -> {status, detail, t_ns}
    this.latest = new Map(); // target -> newest pose
    this.state = {};
    this.connected = false;
    this.heartbeatMs = 1000;
    this.lastServerTns = null;
    this._clockOffsetMs = null; // min over messages of (local ms - server ms)
    this._deviceNames = [];
    this._viewport = null;
    this._nextId = 1;
    this._backoff = MIN_BACKOFF_MS;
    this._closed = false;
    this._ws = null;
    this._watchdog = null;
    this._lastHeard = 0;
    this._open();
  }

  _query() {
    const o = this.options;
    const q = new URLSearchParams();
    if (o.maxRateHz) q.set("max_rate_hz", String(Math.round(o.maxRateHz)));
    if (o.format === "binary") q.set("format", "binary");
    if (o.targets && o.targets.length) q.set("targets", o.targets.join(","));
    if (o.token) q.set("token", o.token);
    const s = q.toString();
    if (!s) return this.url;
    return this.url + (this.url.includes("?") ? "&" : "?") + s;
  }

  _open() {
    if (this._closed) return;
    let ws;
    try {
      ws = new WebSocket(this._query());
    } catch (e) {
      this._emitError(String(e));
      this._retry();
      return;
    }
    ws.binaryType = "arraybuffer";
    this._ws = ws;
    ws.onmessage = (ev) => this._message(ev.data);
    ws.onclose = () => this._lost();
    ws.onerror = () => {}; // onclose follows; the browser says no more than that
  }

  _lost() {
    this._ws = null;
    clearInterval(this._watchdog);
    this._watchdog = null;
    if (this.connected) {
      this.connected = false;
      this._call("onConnection", "closed");
    }
    this._retry();
  }

  _retry() {
    if (this._closed) return;
    setTimeout(() => this._open(), this._backoff);
    this._backoff = Math.min(this._backoff * 2, MAX_BACKOFF_MS);
  }

  _call(name, arg) {
    const f = this.options[name];
    if (typeof f === "function") {
      try {
        f(arg);
      } catch (e) {
        console.error(`trackballd.js: ${name} threw`, e);
      }
    }
  }

  _emitError(message) {
    if (this.options.onError) this._call("onError", message);
    else console.warn("trackballd:", message);
  }

  _heard(serverTns) {
    this._lastHeard = performance.now();
    if (serverTns != null) {
      const off = performance.now() - serverTns / 1e6;
      if (this._clockOffsetMs === null || off < this._clockOffsetMs) this._clockOffsetMs = off;
      this.lastServerTns = serverTns;
    }
  }

  /** Milliseconds between `t_ns` (the daemon's clock) and now, or null before any clock sample. */
  ageMs(t_ns) {
    if (this._clockOffsetMs === null) return null;
    return performance.now() - this._clockOffsetMs - t_ns / 1e6;
  }

  _message(data) {
    if (data instanceof ArrayBuffer) {
      const pose = decodeBinaryPose(data, this._deviceNames);
      if (pose) this._pose(pose);
      return;
    }
    let m;
    try {
      m = JSON.parse(data);
    } catch (e) {
      this._emitError("server sent a message that is not JSON");
      return;
    }
    switch (m.type) {
      case "pose":
        this._pose(m);
        break;
      case "welcome":
        this.connected = true;
        this._backoff = MIN_BACKOFF_MS;
        this.heartbeatMs = m.heartbeat_ms;
        this._deviceNames = m.devices.slice();
        for (const [dev, s] of Object.entries(m.status || {})) {
          const st = { device: dev, ...s };
          this.devices.set(dev, st);
          this._call("onStatus", st);
        }
        this.state = { ...(m.state || {}) };
        this._heard(m.t_ns);
        this._startWatchdog();
        this._call("onConnection", "open");
        this._call("onState", this.state);
        if (this._viewport) this._send({ type: "viewport", ...this._viewport });
        break;
      case "device":
        this._deviceNames[m.index] = m.device;
        break;
      case "status": {
        const st = { device: m.device, status: m.status, detail: m.detail, t_ns: m.t_ns };
        this.devices.set(m.device, st);
        this._heard(m.t_ns);
        this._call("onStatus", st);
        break;
      }
      case "state":
        delete m.type;
        Object.assign(this.state, m);
        this._call("onState", this.state);
        break;
      case "heartbeat":
        this._heard(m.t_ns);
        this.lastSeq = m.last_seq;
        this.superseded = m.superseded;
        break;
      case "error":
        this._emitError(`${m.code}${m.of ? " for " + m.of : ""}: ${m.message}`);
        break;
      case "goodbye":
        break;
      default:
        break; // a newer server's addition
    }
    this._lastHeard = performance.now();
  }

  _pose(p) {
    this.latest.set(p.target, p);
    this._lastHeard = performance.now();
    this._call("onPose", p);
  }

  _startWatchdog() {
    clearInterval(this._watchdog);
    // 3 heartbeats of silence: the daemon or the network is gone; reconnect.
    this._watchdog = setInterval(() => {
      if (performance.now() - this._lastHeard > 3 * this.heartbeatMs && this._ws) {
        this._ws.close();
      }
    }, this.heartbeatMs);
  }

  _send(msg) {
    const id = this._nextId++;
    if (this._ws && this._ws.readyState === WebSocket.OPEN) {
      this._ws.send(JSON.stringify({ ...msg, id }));
      return id;
    }
    return 0;
  }

  /** Back to the configuration's initial poses. Returns the request id (0 if not connected). */
  reset() {
    return this._send({ type: "reset" });
  }

  /** "arcball", "trackball" or "rolling". */
  setMode(mode) {
    return this._send({ type: "mode", mode });
  }

  /** The target the devices move: 0 = eye, objects from 1. */
  selectTarget(target) {
    return this._send({ type: "target", target });
  }

  /** The window you draw in, so the daemon's arcball sphere matches it; re-sent on reconnect.
   *  eye, optional: {t: [x, y, z], q: [w, x, y, z]}. */
  sendViewport(width, height, fovyDeg, eye) {
    this._viewport = { width, height, fovy_deg: fovyDeg };
    if (eye) this._viewport.eye = eye;
    return this._send({ type: "viewport", ...this._viewport });
  }

  close() {
    this._closed = true;
    clearInterval(this._watchdog);
    if (this._ws) this._ws.close();
  }
}

/** The 80-byte POSE frame of docs/protocol.md (`?format=binary`) as a pose object. */
export function decodeBinaryPose(buf, deviceNames = []) {
  if (buf.byteLength !== POSE_FRAME_BYTES) return null;
  const v = new DataView(buf);
  if (v.getUint8(0) !== 0xb7 || v.getUint8(1) !== 0x02) return null;
  const f = (o) => v.getFloat64(o, true);
  const dev = v.getUint16(20, true);
  return {
    seq: Number(v.getBigUint64(4, true)),
    t_ns: Number(v.getBigInt64(12, true)),
    device: deviceNames[dev] ?? String(dev),
    target: v.getUint16(22, true),
    t: [f(24), f(32), f(40)],
    q: [f(48), f(56), f(64), f(72)],
  };
}

/**
 * Put `pose` on a three.js Object3D (a Mesh, a Group, or the camera for target 0).
 * three.js quaternions are (x, y, z, w); trackballd's are [w, x, y, z].
 */
export function applyPose(pose, object3d) {
  const [w, x, y, z] = pose.q;
  object3d.position.set(pose.t[0], pose.t[1], pose.t[2]);
  object3d.quaternion.set(x, y, z, w);
  return object3d;
}

/** The pose as a column-major 4x4 matrix (Float32Array(16)), for WebGL or Matrix4.fromArray. */
export function poseMatrix(pose) {
  return rigidMatrix(pose.t, pose.q);
}

export function rigidMatrix(t, q) {
  const [w, x, y, z] = q;
  const m = new Float32Array(16);
  m[0] = 1 - 2 * (y * y + z * z);
  m[1] = 2 * (x * y + w * z);
  m[2] = 2 * (x * z - w * y);
  m[4] = 2 * (x * y - w * z);
  m[5] = 1 - 2 * (x * x + z * z);
  m[6] = 2 * (y * z + w * x);
  m[8] = 2 * (x * z + w * y);
  m[9] = 2 * (y * z - w * x);
  m[10] = 1 - 2 * (x * x + y * y);
  m[12] = t[0];
  m[13] = t[1];
  m[14] = t[2];
  m[15] = 1;
  return m;
}
