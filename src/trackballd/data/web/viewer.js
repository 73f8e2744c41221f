// The built-in live page: the viewer's scene (trackballd/viewer/renderer.py) in WebGL2.
//
// Same cube colours, grid, lights, Phong terms, projection, ring and HUD lines as the
// moderngl viewer, so the two draw the same pose alike (tests/web compares their pixels).
// Keys as in `trackballd view`: o / Tab next target, m mode, r reset.

import { connect, defaultUrl, rigidMatrix } from "./trackballd.js";

// ----- the scene (viewer/scene.py) -----------------------------------------------------
const FACE_COLORS = [
  [[1, 0, 0], [0.9, 0.2, 0.2]],
  [[-1, 0, 0], [0.2, 0.8, 0.8]],
  [[0, 1, 0], [0.2, 0.8, 0.2]],
  [[0, -1, 0], [0.8, 0.2, 0.8]],
  [[0, 0, 1], [0.25, 0.35, 0.95]],
  [[0, 0, -1], [0.9, 0.85, 0.2]],
];
const GRID_COLOR = [0.45, 0.47, 0.5];
const BACKGROUND = [0.1, 0.11, 0.14];
const LIGHT_WORLD = [2.0, 3.0, 14.0];
const LIGHT2_WORLD = [-2.0, -3.0, -5.0];
const RING_SEGMENTS = 512;
const RING_HALF_WIDTH = 1.0;
const DEFAULT_SCENE = {
  eye: { t: [0, 0, 4], q: [1, 0, 0, 0] },
  objects: [{ t: [0, 0, 0], q: [1, 0, 0, 0] }],
  fovy_deg: 60,
  z_near: 0.1,
  z_far: 100,
  sphere_radius: 0.25,
};

function makeCube(size = 1) {
  const h = 0.5 * size;
  const data = []; // position, normal, colour per vertex
  const idx = [];
  for (const [n, c] of FACE_COLORS) {
    const axis = n.findIndex((v) => v !== 0);
    const u = (axis + 1) % 3;
    const v = (axis + 2) % 3;
    const sign = n[axis];
    const base = data.length / 9;
    for (const [du, dv] of [[-1, -1], [1, -1], [1, 1], [-1, 1]]) {
      const p = [0, 0, 0];
      p[axis] = sign * h;
      p[u] = du * h;
      p[v] = dv * h;
      data.push(...p, ...n, ...c);
    }
    const [a, b, cc, d] = [base, base + 1, base + 2, base + 3];
    if (sign > 0) idx.push(a, b, cc, a, cc, d);
    else idx.push(a, cc, b, a, d, cc);
  }
  return { vertices: new Float32Array(data), indices: new Uint16Array(idx) };
}

function makeGrid(half = 4.0, step = 0.5, y = -1.0) {
  const n = Math.floor(half / step + 1e-9);
  const segs = [];
  for (let i = -n; i <= n; i++) {
    const c = i * step;
    segs.push(c, y, -half, c, y, half, -half, y, c, half, y, c);
  }
  return new Float32Array(segs);
}

// ----- shaders (viewer/shaders.py, in GLSL ES 3.00) -------------------------------------
const MESH_VS = `#version 300 es
uniform mat4 uProjMatrix;
uniform mat4 uModelViewMatrix;
uniform mat4 uNormalMatrix;
in vec3 in_position;
in vec3 in_normal;
in vec3 in_color;
out vec3 vPosition;
out vec3 vNormal;
out vec3 vColor;
void main() {
  vec4 p = uModelViewMatrix * vec4(in_position, 1.0);
  vPosition = p.xyz;
  vNormal = mat3(uNormalMatrix) * in_normal;
  vColor = in_color;
  gl_Position = uProjMatrix * p;
}`;
const MESH_FS = `#version 300 es
precision highp float;
uniform vec3 uLight;
uniform vec3 uLight2;
in vec3 vPosition;
in vec3 vNormal;
in vec3 vColor;
out vec4 fragColor;
void main() {
  vec3 n = normalize(vNormal);
  if (!gl_FrontFacing) n = -n;
  vec3 toLight = normalize(uLight - vPosition);
  vec3 toLight2 = normalize(uLight2 - vPosition);
  vec3 toEye = normalize(-vPosition);
  float d1 = max(dot(n, toLight), 0.0);
  float d2 = max(dot(n, toLight2), 0.0);
  float spec = 0.0;
  if (d1 > 0.0) spec = pow(max(dot(reflect(-toLight, n), toEye), 0.0), 32.0);
  vec3 c = vColor * (0.18 + 0.72 * d1 + 0.30 * d2) + vec3(0.25 * spec);
  fragColor = vec4(min(c, vec3(1.0)), 1.0);
}`;
const LINE_VS = `#version 300 es
uniform mat4 uProjMatrix;
uniform mat4 uModelViewMatrix;
in vec3 in_position;
void main() { gl_Position = uProjMatrix * uModelViewMatrix * vec4(in_position, 1.0); }`;
const LINE_FS = `#version 300 es
precision highp float;
uniform vec3 uColor;
out vec4 fragColor;
void main() { fragColor = vec4(uColor, 1.0); }`;
const RING_VS = `#version 300 es
uniform vec3 uSphere;
uniform float uHalfWidth;
uniform vec2 uViewport;
const int SEGMENTS = ${RING_SEGMENTS};
void main() {
  int i = gl_VertexID / 2;
  float side = (gl_VertexID % 2 == 0) ? -1.0 : 1.0;
  float a = 6.283185307179586 * float(i) / float(SEGMENTS);
  float rad = max(uSphere.z + side * (uHalfWidth + 1.5), 0.0);
  vec2 p = uSphere.xy + rad * vec2(cos(a), sin(a));
  gl_Position = vec4(p / uViewport * 2.0 - 1.0, 0.0, 1.0);
}`;
const RING_FS = `#version 300 es
precision highp float;
uniform vec3 uSphere;
uniform float uHalfWidth;
uniform vec4 uColor;
out vec4 fragColor;
void main() {
  float d = abs(length(gl_FragCoord.xy - uSphere.xy) - uSphere.z);
  float a = 1.0 - smoothstep(uHalfWidth - 0.5, uHalfWidth + 0.5, d);
  if (a <= 0.0) discard;
  fragColor = vec4(uColor.rgb, uColor.a * a);
}`;

// ----- matrices (geometry/matrices.py, column-major) -------------------------------------
function mul(a, b) {
  const out = new Float32Array(16);
  for (let c = 0; c < 4; c++)
    for (let r = 0; r < 4; r++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
      out[c * 4 + r] = s;
    }
  return out;
}

function rigidInverse(t, q) {
  const [w, x, y, z] = q;
  const m = rigidMatrix([0, 0, 0], [w, -x, -y, -z]); // R^T
  const it = [
    -(m[0] * t[0] + m[4] * t[1] + m[8] * t[2]),
    -(m[1] * t[0] + m[5] * t[1] + m[9] * t[2]),
    -(m[2] * t[0] + m[6] * t[1] + m[10] * t[2]),
  ];
  m[12] = it[0];
  m[13] = it[1];
  m[14] = it[2];
  return m;
}

function projection(fovyDeg, aspect, near, far) {
  const f = 1 / Math.tan((fovyDeg * Math.PI) / 360);
  const m = new Float32Array(16);
  m[0] = f / aspect;
  m[5] = f;
  m[10] = (far + near) / (near - far);
  m[11] = -1;
  m[14] = (2 * far * near) / (near - far);
  return m;
}

function applyPoint(m, p) {
  return [
    m[0] * p[0] + m[4] * p[1] + m[8] * p[2] + m[12],
    m[1] * p[0] + m[5] * p[1] + m[9] * p[2] + m[13],
    m[2] * p[0] + m[6] * p[1] + m[10] * p[2] + m[14],
  ];
}

// The controller's sphere as the viewer sees it (viewer/viewmath.py arcball_sphere).
function arcballSphere(eye, centre, width, height, fovy, near, far, fraction) {
  const p = applyPoint(rigidInverse(eye.t, eye.q), centre.t);
  const proj = projection(fovy, width / height, near, far);
  const cw = proj[3] * p[0] + proj[7] * p[1] + proj[11] * p[2] + proj[15];
  if (cw <= 1e-12) return null;
  const cx = (proj[0] * p[0] + proj[4] * p[1] + proj[8] * p[2] + proj[12]) / cw;
  const cy = (proj[1] * p[0] + proj[5] * p[1] + proj[9] * p[2] + proj[13]) / cw;
  return [(cx + 1) * 0.5 * width, (cy + 1) * 0.5 * height, fraction * Math.min(width, height)];
}

// ----- GL --------------------------------------------------------------------------------
function program(gl, vs, fs) {
  const p = gl.createProgram();
  for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
    const s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    gl.attachShader(p, s);
  }
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
  const u = {};
  const n = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < n; i++) {
    const name = gl.getActiveUniform(p, i).name;
    u[name] = gl.getUniformLocation(p, name);
  }
  return { p, u };
}

class Renderer {
  constructor(canvas) {
    // No multisampling and an opaque buffer: what the headless moderngl renderer draws.
    const gl = canvas.getContext("webgl2", { antialias: false, alpha: false, depth: true });
    if (!gl) throw new Error("this browser has no WebGL2");
    this.gl = gl;
    this.canvas = canvas;
    this.mesh = program(gl, MESH_VS, MESH_FS);
    this.line = program(gl, LINE_VS, LINE_FS);
    this.ring = program(gl, RING_VS, RING_FS);

    const cube = makeCube();
    this.cubeVao = gl.createVertexArray();
    gl.bindVertexArray(this.cubeVao);
    const vbo = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, vbo);
    gl.bufferData(gl.ARRAY_BUFFER, cube.vertices, gl.STATIC_DRAW);
    const ibo = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, ibo);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, cube.indices, gl.STATIC_DRAW);
    this.cubeCount = cube.indices.length;
    ["in_position", "in_normal", "in_color"].forEach((name, i) => {
      const loc = gl.getAttribLocation(this.mesh.p, name);
      gl.enableVertexAttribArray(loc);
      gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 36, 12 * i);
    });

    const grid = makeGrid();
    this.gridVao = gl.createVertexArray();
    gl.bindVertexArray(this.gridVao);
    gl.bindBuffer(gl.ARRAY_BUFFER, gl.createBuffer());
    gl.bufferData(gl.ARRAY_BUFFER, grid, gl.STATIC_DRAW);
    const gloc = gl.getAttribLocation(this.line.p, "in_position");
    gl.enableVertexAttribArray(gloc);
    gl.vertexAttribPointer(gloc, 3, gl.FLOAT, false, 12, 0);
    this.gridCount = grid.length / 3;
    this.ringVao = gl.createVertexArray();
    gl.bindVertexArray(null);
  }

  /** Draws `frame` = {eye, objects: [{t, q}], sphere|null, fovy, near, far}. */
  draw(frame) {
    const gl = this.gl;
    const w = this.canvas.width;
    const h = this.canvas.height;
    gl.viewport(0, 0, w, h);
    gl.clearColor(BACKGROUND[0], BACKGROUND[1], BACKGROUND[2], 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    gl.disable(gl.BLEND);
    gl.disable(gl.CULL_FACE);
    const proj = projection(frame.fovy, w / h, frame.near, frame.far);
    const eyeInv = rigidInverse(frame.eye.t, frame.eye.q);

    gl.useProgram(this.line.p);
    gl.uniformMatrix4fv(this.line.u.uProjMatrix, false, proj);
    gl.uniformMatrix4fv(this.line.u.uModelViewMatrix, false, eyeInv);
    gl.uniform3fv(this.line.u.uColor, GRID_COLOR);
    gl.bindVertexArray(this.gridVao);
    gl.drawArrays(gl.LINES, 0, this.gridCount);

    gl.enable(gl.CULL_FACE);
    gl.frontFace(gl.CCW);
    gl.cullFace(gl.BACK);
    gl.useProgram(this.mesh.p);
    gl.uniformMatrix4fv(this.mesh.u.uProjMatrix, false, proj);
    gl.uniform3fv(this.mesh.u.uLight, applyPoint(eyeInv, LIGHT_WORLD));
    gl.uniform3fv(this.mesh.u.uLight2, applyPoint(eyeInv, LIGHT2_WORLD));
    gl.bindVertexArray(this.cubeVao);
    for (const o of frame.objects) {
      const mvm = mul(eyeInv, rigidMatrix(o.t, o.q));
      const nm = mvm.slice();
      nm[12] = nm[13] = nm[14] = 0; // rigid: the rotation is its own inverse transpose
      gl.uniformMatrix4fv(this.mesh.u.uModelViewMatrix, false, mvm);
      gl.uniformMatrix4fv(this.mesh.u.uNormalMatrix, false, nm);
      gl.drawElements(gl.TRIANGLES, this.cubeCount, gl.UNSIGNED_SHORT, 0);
    }

    gl.disable(gl.DEPTH_TEST);
    gl.disable(gl.CULL_FACE);
    if (frame.sphere && frame.sphere[2] > 0) {
      gl.enable(gl.BLEND);
      gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
      gl.useProgram(this.ring.p);
      gl.uniform3fv(this.ring.u.uSphere, frame.sphere);
      gl.uniform1f(this.ring.u.uHalfWidth, RING_HALF_WIDTH);
      gl.uniform2f(this.ring.u.uViewport, w, h);
      gl.uniform4f(this.ring.u.uColor, 1, 1, 1, 1);
      gl.bindVertexArray(this.ringVao);
      gl.drawArrays(gl.TRIANGLE_STRIP, 0, 2 * (RING_SEGMENTS + 1));
      gl.disable(gl.BLEND);
    }
    gl.bindVertexArray(null);
  }
}

// ----- the page ------------------------------------------------------------------------
function hudLines(v) {
  const fps = v.fps === null ? "-" : v.fps.toFixed(1).padStart(5);
  const age = v.ageMs === null ? "-" : `${v.ageMs.toFixed(1).padStart(6)} ms`;
  const target = v.target === null ? "-" : v.target === 0 ? "eye" : `object ${v.target}`;
  return [
    `fps ${fps}   pose age ${age}`,
    `device ${v.device || "-"} (${v.status || "-"})`,
    `mode ${v.mode || "-"}   target ${target}`,
    `source ${v.source}`,
  ];
}

function b64(bytes) {
  let s = "";
  for (let i = 0; i < bytes.length; i += 0x8000) {
    s += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  }
  return btoa(s);
}

function main() {
  const canvas = document.getElementById("view");
  const hud = document.getElementById("hud");
  let renderer;
  try {
    renderer = new Renderer(canvas);
  } catch (e) {
    hud.textContent = `cannot draw: ${e.message}`;
    hud.dataset.status = "error";
    return;
  }
  const params = new URLSearchParams(location.hash.slice(1));
  const url = defaultUrl();
  const poses = new Map();
  let newest = null;
  let frames = 0;
  let fps = null;
  let fpsT0 = performance.now();
  let fpsN = 0;

  const tb = connect(url, {
    token: params.get("token") || undefined,
    onPose: (p) => {
      poses.set(p.target, p);
      if (!newest || p.t_ns >= newest.t_ns) newest = p;
    },
    onStatus: () => {},
    onConnection: () => {},
    onState: () => {},
  });

  function scene() {
    return { ...DEFAULT_SCENE, ...(tb.state.scene || {}) };
  }

  function resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
    }
    if (tb.connected && (resize.sent !== `${w}x${h}` || resize.conn !== tb._ws)) {
      tb.sendViewport(w, h, scene().fovy_deg);
      resize.sent = `${w}x${h}`;
      resize.conn = tb._ws;
    }
  }

  function frameState() {
    const s = scene();
    const eye = poses.get(0) || s.eye;
    const objs = new Map(s.objects.map((o, i) => [i + 1, o]));
    for (const [t, p] of poses) if (t !== 0) objs.set(t, p);
    const target = tb.state.target ?? 1;
    const centre = target === 0 ? { t: [0, 0, 0] } : objs.get(target) || { t: [0, 0, 0] };
    const sphere = arcballSphere(
      eye, centre, canvas.width, canvas.height, s.fovy_deg, s.z_near, s.z_far, s.sphere_radius,
    );
    const sorted = [...objs.entries()].sort((a, b) => a[0] - b[0]);
    return {
      eye: { t: eye.t, q: eye.q },
      objects: sorted.map(([, o]) => ({ t: o.t, q: o.q })),
      targets: sorted.map(([t]) => t),
      sphere,
      fovy: s.fovy_deg,
      near: s.z_near,
      far: s.z_far,
    };
  }

  function deviceStatus() {
    if (!tb.connected) return "no daemon";
    const dev = newest ? newest.device : [...tb.devices.keys()][0];
    const st = dev !== undefined ? tb.devices.get(dev) : undefined;
    return st ? st.status : "connected";
  }

  function updateHud() {
    const status = deviceStatus();
    const dev = newest ? newest.device : [...tb.devices.keys()][0] || "";
    const lines = hudLines({
      fps,
      // The clock offset includes the fastest message's latency: clamp the rest at 0.
      ageMs: newest && tb.ageMs(newest.t_ns) !== null ? Math.max(0, tb.ageMs(newest.t_ns)) : null,
      device: dev,
      status,
      mode: tb.state.mode,
      target: tb.state.target ?? null,
      source: url,
    });
    hud.textContent = lines.join("\n");
    hud.dataset.status = status;
  }

  function tick() {
    resize();
    const f = frameState();
    renderer.draw(f);
    frames++;
    fpsN++;
    const now = performance.now();
    if (now - fpsT0 >= 500) {
      fps = (1000 * fpsN) / (now - fpsT0);
      fpsT0 = now;
      fpsN = 0;
    }
    updateHud();
    requestAnimationFrame(tick);
  }

  window.addEventListener("keydown", (ev) => {
    const n = Math.max(scene().objects.length, ...[...poses.keys()]);
    if (ev.key === "o" || ev.key === "Tab") {
      const t = tb.state.target ?? 1;
      tb.selectTarget(t === 0 ? 1 : t < n ? t + 1 : 0);
      ev.preventDefault();
    } else if (ev.key === "m") {
      tb.setMode(tb.state.mode === "arcball" ? "trackball" : "arcball");
    } else if (ev.key === "r") {
      tb.reset();
    }
  });

  // For tests and the benchmark: draw now and read the pixels in the same task (the
  // drawing buffer is only defined until the frame is composited).
  window.trackballdView = {
    snapshot() {
      resize();
      const f = frameState();
      renderer.draw(f);
      const gl = renderer.gl;
      const w = canvas.width;
      const h = canvas.height;
      const px = new Uint8Array(w * h * 4);
      gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
      return { width: w, height: h, rgba: b64(px), frame: f, seq: newest ? newest.seq : null };
    },
    get frames() {
      return frames;
    },
    get fps() {
      return fps;
    },
    get connected() {
      return tb.connected;
    },
    connection: tb,
  };
  requestAnimationFrame(tick);
}

main();
