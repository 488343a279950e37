// The participant's camera in viser's page: head-coupled off-axis projection onto the rig's
// wall screen (or a plain perspective view for a monitor), a camera nothing but the tracker
// moves, and a log of which tracker sample each rendered frame showed (for the latency figure).
//
// Runs inside viser 1.1.1's client through two private hooks (pinned in pyproject.toml and
// checked by tests/view): its run-JavaScript message (sent by experiment/view/viser_shim.py) and
// window.__viserMutable (three.js r186 objects). The math is Kooima's generalized perspective projection; experiment/view/projection.py
// is its reference in Python.
(function install() {
  const m = window.__viserMutable;
  if (!m || !m.camera || !m.scene) {
    setTimeout(install, 50);
    return;
  }
  if (window.__hil && window.__hil.camera === m.camera) return;
  const cam = m.camera;
  const V = cam.position.constructor;
  const M4 = cam.matrix.constructor;
  const H = (window.__hil = {
    camera: cam,
    mode: "monitor", // "wall": off-axis through the screen; "monitor": perspective
    screen: null, // {pa, pb, pc}: lower-left, lower-right, upper-left corners, scene frame [m]
    fov: 60, // [deg] vertical, monitor mode
    heading: [1, 0, 0], // monitor mode: where the eye looks
    eye: [0, 4.25, 1.65],
    seq: -1,
    near: 0.05,
    far: 3000,
    frames: [], // [seq, wall time ms] of each rendered frame that showed a new eye
    shown: -1,
    ready: true,
  });
  const root = () => m.nodeRefFromName[""] || m.scene; // viser's z-up root frame
  const toThree = (p) => new V(p[0], p[1], p[2]).applyMatrix4(root().matrixWorld);

  const ownUpdate = cam.updateMatrixWorld.bind(cam);
  const ownProjection = cam.updateProjectionMatrix.bind(cam);
  cam.updateMatrixWorld = function (force) {
    const e = toThree(H.eye);
    if (H.mode === "wall" && H.screen) {
      this.near = H.near; // three derives depth uniforms from these: keep them those of the frustum
      this.far = H.far;
      const pa = toThree(H.screen.pa), pb = toThree(H.screen.pb), pc = toThree(H.screen.pc);
      const vr = pb.clone().sub(pa).normalize();
      const vu = pc.clone().sub(pa).normalize();
      const vn = new V().crossVectors(vr, vu).normalize();
      this.position.copy(e);
      this.quaternion.setFromRotationMatrix(new M4().makeBasis(vr, vu, vn));
      const va = pa.clone().sub(e), vb = pb.clone().sub(e), vc = pc.clone().sub(e);
      const d = -va.dot(vn);
      if (d > 1e-6) {
        // The asymmetric frustum (l, r, b, t at the near plane), handed to three's own
        // projection as a window of a symmetric one, so three builds the matrix it expects
        // (its depth conventions included) and a resize cannot undo it.
        const k = H.near / d;
        const l = vr.dot(va) * k, r = vr.dot(vb) * k, b = vu.dot(va) * k, t = vu.dot(vc) * k;
        const w = Math.max(Math.abs(l), Math.abs(r)), h = Math.max(Math.abs(b), Math.abs(t));
        this.fov = (2 * Math.atan(h / H.near) * 180) / Math.PI;
        this.aspect = w / h;
        this.zoom = 1;
        this.filmOffset = 0;
        this.view = { enabled: true, fullWidth: 2 * w, fullHeight: 2 * h, offsetX: l + w, offsetY: h - t,
                      width: r - l, height: t - b };
        ownProjection();
      }
    } else {
      const h = H.heading;
      this.position.copy(e);
      this.up.copy(toThree([0, 0, 1]).sub(toThree([0, 0, 0])).normalize());
      this.lookAt(toThree([H.eye[0] + h[0], H.eye[1] + h[1], H.eye[2] + h[2]]));
      if (this.view || this.fov !== H.fov || this.near !== H.near || this.far !== H.far) {
        this.view = null;
        this.fov = H.fov; this.near = H.near; this.far = H.far;
        ownProjection();
      }
    }
    return ownUpdate(force);
  };

  // Nothing but the tracker moves this camera: no mouse, touch, wheel or key gesture.
  const lock = () => {
    const cc = m.cameraControl;
    if (cc) {
      cc.mouseButtons.left = 0; cc.mouseButtons.middle = 0; cc.mouseButtons.right = 0; cc.mouseButtons.wheel = 0;
      cc.touches.one = 0; cc.touches.two = 0; cc.touches.three = 0;
    }
  };
  lock();
  setInterval(lock, 1000);
  for (const kind of ["keydown", "keyup"]) {
    window.addEventListener(kind, (ev) => {
      const t = ev.target;
      if (t && (t.tagName === "INPUT" || t.tagName === "TEXTAREA")) return; // typing an answer
      ev.stopImmediatePropagation();
    }, true);
  }

  // the sky is the scene's background, in the fog's colour (a dome of big triangles is
  // rasterized wrongly under a wide off-axis frustum); black between trials. It waits for the
  // fog: a page that connects mid-trial hears its sky before viser has sent the fog.
  function applySky() {
    if (!("sky" in H) || !m.scene.fog || H.skyShown === H.sky) return;
    const s = H.sky;
    m.scene.background = s ? m.scene.fog.color.clone().setRGB(s[0] / 255, s[1] / 255, s[2] / 255)
                           : m.scene.fog.color.clone().setRGB(0, 0, 0);
    H.skyShown = H.sky;
    m.requestRender();
  }

  m.scene.onAfterRender = function () {
    applySky();
    if (H.seq !== H.shown) {
      H.shown = H.seq;
      H.frames.push([H.seq, performance.timeOrigin + performance.now()]);
      if (H.frames.length > 20000) H.frames.splice(0, 10000);
    }
  };

  H.configure = function (c) {
    Object.assign(H, c);
    applySky();
    m.requestRender();
  };
  H.setEye = function (seq, x, y, z) {
    H.seq = seq;
    H.eye = [x, y, z];
    m.requestRender();
  };
  m.requestRender();
})();
