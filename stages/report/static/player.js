/* The clip page's 3D player: the human skeleton and each robot (its URDF and meshes, through
 * three.js and urdf-loader) on one floor, played on one time slider that also moves the cursor
 * of the plots (uPlot). Data arrive by <script src> (works from file://):
 *   assets/robots/<name>/robot.js  -> MF.robot({name, urdf, meshes: {file: base64 STL}, base_body, feet})
 *   clips/<item>.data.js           -> MF.clip({fps, frames, human, robots: [...]})
 * The page shows the frame number in #mf-frame (data-frame), which the browser test reads. */
(function () {
  "use strict";
  const MF = (window.MF = window.MF || {});
  MF.robots = MF.robots || {};
  MF.robot = (r) => { MF.robots[r.name] = r; };
  MF.clip = (c) => { MF.data = c; };

  const COLOURS = [0x8fa3bf, 0xb5a48f, 0x9fbf8f, 0xbf8fae];
  const SIM_COLOUR = 0xe8833a;

  function bytes(b64) {
    const bin = atob(b64);
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }

  /* int16 little-endian array {scale, shape, b64} -> Float32Array of value / scale */
  function decode(a) {
    const raw = new Int16Array(bytes(a.b64).buffer);
    const out = new Float32Array(raw.length);
    for (let i = 0; i < raw.length; i++) out[i] = raw[i] / a.scale;
    out.shape = a.shape;
    return out;
  }

  function row(arr, t) {
    const w = arr.shape[1] * (arr.shape[2] || 1);
    const k = Math.min(t, arr.shape[0] - 1);
    return arr.subarray(k * w, (k + 1) * w);
  }

  /* One robot instance from its URDF; meshes parsed once per robot and shared by its copies. */
  function makeRobot(V, spec, colour, opacity) {
    const THREE = V.THREE;
    const stl = new V.STLLoader();
    spec._geoms = spec._geoms || {};
    const byBase = {};
    for (const name of Object.keys(spec.meshes)) byBase[name.split("/").pop()] = name;
    const loader = new V.URDFLoader();
    const material = new THREE.MeshStandardMaterial({
      color: colour, roughness: 0.65, metalness: 0.1,
      transparent: opacity < 1, opacity: opacity, depthWrite: opacity >= 1,
    });
    loader.loadMeshCb = (path, manager, _material, done) => {
      const key = spec.meshes[path] ? path : byBase[path.split("/").pop()];
      if (!key) {
        console.error("player: mesh " + path + " of " + spec.name + " is not in its robot.js");
        done(null, new Error("mesh " + path + " missing"));
        return;
      }
      if (!spec._geoms[key]) {
        const g = stl.parse(bytes(spec.meshes[key]).buffer);
        g.computeVertexNormals();
        spec._geoms[key] = g;
      }
      done(new THREE.Mesh(spec._geoms[key], material));
    };
    const robot = loader.parse(spec.urdf, "");
    robot.traverse((o) => { if (o.isMesh) o.material = material; });
    return robot;
  }

  /* Put a URDF robot so that its base body has the given world pose, joints set first. */
  function pose(THREE, robot, baseBody, names, q, pos, quat, tmp) {
    for (let j = 0; j < names.length; j++) {
      const joint = robot.joints[names[j]];
      if (joint) joint.setJointValue(q[j]);
    }
    robot.position.set(0, 0, 0);
    robot.quaternion.identity();
    robot.updateMatrixWorld(true);
    const link = robot.links[baseBody] || robot;
    tmp.rel.copy(robot.matrixWorld).invert().multiply(link.matrixWorld); // root -> base body
    tmp.base.compose(tmp.p.set(pos[0], pos[1], pos[2]),
      tmp.q.set(quat[1], quat[2], quat[3], quat[0]).normalize(), tmp.one);
    tmp.root.copy(tmp.base).multiply(tmp.rel.invert());
    tmp.root.decompose(robot.position, robot.quaternion, tmp.s);
    robot.updateMatrixWorld(true);
  }

  function start() {
    const data = MF.data;
    const V = window.MFVendor;
    const view = document.getElementById("mf-view");
    const status = document.getElementById("mf-status");
    if (!data || !V || !view) { if (status) status.textContent = "player data missing"; return; }
    const THREE = V.THREE;
    let renderer;
    try {
      renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    } catch (e) {
      status.textContent = "3D view unavailable: this browser has no WebGL (" + e.message + ")";
      return setupTimeline(data, () => {});
    }
    renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    const width = view.clientWidth, height = view.clientHeight;
    renderer.setSize(width, height);
    view.appendChild(renderer.domElement);
    const scene = new THREE.Scene();
    scene.background = new THREE.Color(0xf4f5f7);
    scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8a8a, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(3, -4, 6);
    scene.add(sun);
    const grid = new THREE.GridHelper(40, 80, 0xb0b4ba, 0xd5d8dc);
    grid.rotation.x = Math.PI / 2; // three's grid lies in XZ; the data are Z up
    scene.add(grid);

    const tmp = { rel: new THREE.Matrix4(), base: new THREE.Matrix4(), root: new THREE.Matrix4(),
      p: new THREE.Vector3(), q: new THREE.Quaternion(), s: new THREE.Vector3(), one: new THREE.Vector3(1, 1, 1) };
    const movers = [];
    const lanes = [];

    if (data.human) {
      const h = data.human;
      const pos = decode(h.positions_m);
      const bones = [];
      h.parents.forEach((p, j) => { if (p >= 0) bones.push([p, j]); });
      const geo = new THREE.BufferGeometry();
      const buf = new Float32Array(bones.length * 6);
      geo.setAttribute("position", new THREE.BufferAttribute(buf, 3));
      const lines = new THREE.LineSegments(geo, new THREE.LineBasicMaterial({ color: 0x30343a }));
      const dotsGeo = new THREE.BufferGeometry();
      const dots = new Float32Array(h.parents.length * 3);
      dotsGeo.setAttribute("position", new THREE.BufferAttribute(dots, 3));
      const points = new THREE.Points(dotsGeo, new THREE.PointsMaterial({ color: 0xc0392b, size: 0.035 }));
      scene.add(lines, points);
      const [hx, hy] = h.lane_xy_m;
      lanes.push(h.lane_xy_m);
      movers.push((t) => {
        const p = row(pos, t);
        bones.forEach(([a, b], k) => {
          buf.set([p[3 * a] + hx, p[3 * a + 1] + hy, p[3 * a + 2], p[3 * b] + hx, p[3 * b + 1] + hy, p[3 * b + 2]], 6 * k);
        });
        for (let j = 0; j < h.parents.length; j++) {
          dots[3 * j] = p[3 * j] + hx; dots[3 * j + 1] = p[3 * j + 1] + hy; dots[3 * j + 2] = p[3 * j + 2];
        }
        geo.attributes.position.needsUpdate = true;
        dotsGeo.attributes.position.needsUpdate = true;
        geo.computeBoundingSphere();
      });
    }

    const simToggle = document.getElementById("mf-sim");
    const marker = new THREE.CircleGeometry(0.09, 24);
    data.robots.forEach((r, i) => {
      const spec = MF.robots[r.robot];
      if (!spec) { status.textContent = "robot " + r.robot + " missing"; return; }
      const ref = makeRobot(V, spec, COLOURS[i % COLOURS.length], 1);
      scene.add(ref);
      lanes.push(r.lane_xy_m);
      const base = decode(r.base_pos_m), quat = decode(r.base_quat), q = decode(r.joints_rad);
      const sim = r.sims.find((s) => s.mode === "free") || r.sims[0];
      let simRobot = null, simArr = null;
      if (sim) {
        simRobot = makeRobot(V, spec, SIM_COLOUR, 0.55);
        simRobot.visible = false;
        scene.add(simRobot);
        simArr = { base: decode(sim.base_pos_m), quat: decode(sim.base_quat), q: decode(sim.joints_rad),
          contact: sim.foot_contact ? decode(sim.foot_contact) : null };
      }
      const feet = (spec.feet || []).map(() => {
        const m = new THREE.Mesh(marker, new THREE.MeshBasicMaterial({ color: 0x2e86de, transparent: true, opacity: 0.8 }));
        m.visible = false;
        scene.add(m);
        return m;
      });
      const lane = [r.lane_xy_m[0], r.lane_xy_m[1], 0];
      const at = (arr, t) => { const v = row(arr, t); return [v[0] + lane[0], v[1] + lane[1], v[2] + lane[2]]; };
      movers.push((t) => {
        pose(THREE, ref, spec.base_body, r.joint_names, row(q, t), at(base, t), row(quat, t), tmp);
        const showSim = simRobot && simToggle && simToggle.checked && t < sim.frames;
        if (simRobot) {
          simRobot.visible = !!showSim;
          if (showSim) pose(THREE, simRobot, spec.base_body, r.joint_names, row(simArr.q, t), at(simArr.base, t), row(simArr.quat, t), tmp);
        }
        const c = simArr && simArr.contact && t < sim.frames ? row(simArr.contact, t) : null;
        const body = showSim ? simRobot : ref;
        feet.forEach((m, k) => {
          const link = body.links[spec.feet[k]];
          m.visible = !!(c && c[k] > 0 && link);
          if (m.visible) {
            link.getWorldPosition(tmp.p);
            m.position.set(tmp.p.x, tmp.p.y, 0.002);
          }
        });
      });
    });

    let meshes = 0;
    scene.traverse((o) => { if (o.isMesh && o.geometry && o.geometry.attributes.position) meshes += 1; });
    view.dataset.meshes = String(meshes); // read by the browser test: the robots' meshes are drawn

    const camera = new THREE.PerspectiveCamera(40, width / height, 0.05, 200);
    camera.up.set(0, 0, 1);
    // the figures stand side by side across the direction of travel; the camera looks at them
    // from the front (from where they walk to), a little from the side and above
    const travel = new THREE.Vector3(data.travel_xy[0], data.travel_xy[1], 0);
    const across = new THREE.Vector3(-travel.y, travel.x, 0);
    const ends = lanes.map((l) => l[0] * across.x + l[1] * across.y);
    const spread = ends.length ? Math.max(...ends) - Math.min(...ends) : 0;
    const mid = across.clone().multiplyScalar(ends.length ? (Math.min(...ends) + Math.max(...ends)) / 2 : 0);
    const dist = 3.6 + 1.1 * spread;
    const eye = travel.clone().multiplyScalar(dist).addScaledVector(across, -0.35 * dist);
    camera.position.set(mid.x + eye.x, mid.y + eye.y, 1.6);
    const controls = new V.OrbitControls(camera, renderer.domElement);
    controls.target.set(mid.x, mid.y, 0.8);
    controls.update();

    let follow = true;
    const followBox = document.getElementById("mf-follow");
    if (followBox) followBox.addEventListener("change", () => { follow = followBox.checked; });
    const first = scene.children.find((o) => o.isURDFRobot);
    const firstLane = lanes[data.human ? 1 : 0] || [0, 0];
    const at = new THREE.Vector3();
    function draw(t) {
      movers.forEach((m) => m(t));
      if (follow && first) { // keep the figures' progress along the travel in view
        const along = (first.position.x - firstLane[0]) * travel.x + (first.position.y - firstLane[1]) * travel.y;
        at.set(mid.x, mid.y, 0.8).addScaledVector(travel, along);
        const shift = at.clone().sub(controls.target);
        controls.target.add(shift);
        camera.position.add(shift);
        controls.update();
      }
      renderer.render(scene, camera);
    }
    controls.addEventListener("change", () => renderer.render(scene, camera));
    if (simToggle) simToggle.addEventListener("change", () => draw(MF.frame || 0));
    setupTimeline(data, draw);
  }

  /* Slider, play button, frame counter and plots, all on one frame index. */
  function setupTimeline(data, draw) {
    const slider = document.getElementById("mf-slider");
    const counter = document.getElementById("mf-frame");
    const clock = document.getElementById("mf-time");
    const play = document.getElementById("mf-play");
    const speed = document.getElementById("mf-speed");
    slider.max = String(data.frames - 1);
    const plots = makePlots(data, (t) => seek(t));
    function seek(t) {
      t = Math.max(0, Math.min(data.frames - 1, Math.round(t)));
      MF.frame = t;
      slider.value = String(t);
      counter.textContent = String(t);
      counter.dataset.frame = String(t);
      clock.textContent = (t / data.fps).toFixed(2) + " s";
      draw(t);
      plots.forEach((p) => p.cursor(t / data.fps));
    }
    slider.addEventListener("input", () => { stop(); seek(Number(slider.value)); });
    let timer = null, t0 = 0, f0 = 0;
    function stop() { if (timer) cancelAnimationFrame(timer); timer = null; play.textContent = "▶ play"; }
    function tick(now) {
      const rate = Number(speed.value) || 1;
      const f = f0 + ((now - t0) / 1000) * data.fps * rate;
      if (f >= data.frames - 1) { seek(data.frames - 1); stop(); return; }
      seek(f);
      timer = requestAnimationFrame(tick);
    }
    play.addEventListener("click", () => {
      if (timer) return stop();
      if (MF.frame >= data.frames - 1) seek(0);
      t0 = performance.now(); f0 = MF.frame || 0;
      play.textContent = "❚❚ pause";
      timer = requestAnimationFrame(tick);
    });
    document.addEventListener("keydown", (e) => {
      if (e.target.tagName === "INPUT" && e.target.type !== "range") return;
      if (e.key === " ") { e.preventDefault(); play.click(); }
      if (e.key === "ArrowRight") { stop(); seek((MF.frame || 0) + 1); }
      if (e.key === "ArrowLeft") { stop(); seek((MF.frame || 0) - 1); }
    });
    seek(0);
  }

  /* One uPlot per robot: the joints that move most (rad), and the simulated foot contacts. */
  function makePlots(data, onSeek) {
    const host = document.getElementById("mf-plots");
    if (!host || !window.uPlot) return [];
    const out = [];
    const time = Array.from({ length: data.frames }, (_, k) => k / data.fps);
    data.robots.forEach((r) => {
      const q = decode(r.joints_rad);
      const n = r.joint_names.length;
      const series = [{ label: "time (s)", value: (u, v) => (v == null ? "" : v.toFixed(2) + " s") }];
      const cols = [time];
      const palette = ["#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#76b7b2", "#b07aa1"];
      r.plot_joints.forEach((j, k) => {
        cols.push(time.map((_, t) => q[Math.min(t, q.shape[0] - 1) * n + j]));
        series.push({ label: r.joint_names[j] + " (rad)", stroke: palette[k % palette.length], width: 1.2,
          value: (u, v) => (v == null ? "" : v.toFixed(3) + " rad") });
      });
      if (r.contacts) {
        const c = decode(r.contacts);
        const f = r.foot_names.length;
        r.foot_names.forEach((name, k) => {
          cols.push(time.map((_, t) => (c[t * f + k] > 0 ? 3 + 0.6 * k : null)));
          series.push({ label: name + " stance (planned)", stroke: "#59a14f", width: 4, scale: "contact",
            spanGaps: false, value: (u, v) => (v == null ? "no" : "yes") });
        });
      }
      const sim = r.sims.find((s) => s.mode === "free") || r.sims[0];
      if (sim && sim.foot_contact) {
        const c = decode(sim.foot_contact);
        ["left", "right"].forEach((side, k) => {
          cols.push(time.map((_, t) => (t < sim.frames && c[t * 2 + k] > 0 ? 0.5 + k : null)));
          series.push({ label: side + " foot contact (" + sim.stage + ")", stroke: k ? "#1f4e79" : "#2e86de",
            width: 5, scale: "contact", spanGaps: false, value: (u, v) => (v == null ? "no" : "yes") });
        });
      }
      const box = document.createElement("div");
      box.className = "mf-plot";
      const title = document.createElement("h4");
      title.textContent = r.label + ": joint angles and foot contacts";
      box.appendChild(title);
      host.appendChild(box);
      let at = 0;
      const cursor = {
        hooks: { draw: [(u) => {
          const x = u.valToPos(at, "x", true);
          const ctx = u.ctx;
          ctx.save(); ctx.strokeStyle = "#c0392b"; ctx.lineWidth = 2;
          ctx.beginPath(); ctx.moveTo(x, u.bbox.top); ctx.lineTo(x, u.bbox.top + u.bbox.height); ctx.stroke();
          ctx.restore();
        }] },
      };
      const u = new window.uPlot({
        width: Math.min(host.clientWidth || 600, 640), height: 220, series: series, plugins: [cursor],
        scales: { x: { time: false }, contact: { range: [0, 12] } },
        axes: [{ label: "time (s)" }, { label: "joint angle (rad)" }],
        legend: { live: true },
      }, cols, box);
      u.over.addEventListener("click", (e) => onSeek(u.posToVal(e.offsetX, "x") * data.fps));
      out.push({ cursor: (tSec) => { at = tSec; u.redraw(false); } });
    });
    return out;
  }

  window.addEventListener("load", start);
})();
