// The report's 3-D replay of a 6-DOF run (servocell.replay writes the data at run time).
//
// Every pose comes from the data: the world frames of each robot's links, the stereo
// frame, the visibility flags. This file only draws them with three.js (window.THREE,
// bundled into the page once) and plays them: play/pause, a frame slider, orbit.
//
// For tests and the curious, window.servocellReplay.viewers[i] exposes the scene,
// the camera, the renderer, setFrame(k), setTime(t), frame (the frame shown), and
// the drawn objects (toolPoint, referenceMarkers, toolMarkers, links, shapes: a URDF
// robot's link meshes, each placed in one of its chain's frames).
(function () {
  "use strict";
  const THREE = window.THREE;
  const COLOURS = {
    camera: 0x1f77b4,
    tool: 0x2ca02c,
    joint: 0x444444,
    seenBoth: 0x1a9e3a, // both cameras see the marker
    seenOne: 0xf0a020, // only one of the two
    unseen: 0xd62728, // neither
    target: 0xffc400,
    path: 0x9467bd,
    frustumLeft: 0xff7f0e,
    frustumRight: 0x8c564b,
  };
  const FPS = 24;

  /** A THREE.Matrix4 from a row-major [R | p] of 12 numbers. */
  function pose(r) {
    const m = new THREE.Matrix4();
    m.set(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11], 0, 0, 0, 1);
    return m;
  }

  function origin(r) {
    return new THREE.Vector3(r[3], r[7], r[11]);
  }

  /** Colour of a marker from its flag: 1 left camera, 2 right, 3 both, 0 neither. */
  function seenColour(flag) {
    if (flag === 3) return COLOURS.seenBoth;
    return flag === 0 ? COLOURS.unseen : COLOURS.seenOne;
  }

  /** A solid cylinder from a to b (its length and direction set by placeBetween). */
  function rod(radius, colour) {
    const geo = new THREE.CylinderGeometry(radius, radius, 1, 16);
    const mesh = new THREE.Mesh(geo, new THREE.MeshStandardMaterial({ color: colour }));
    mesh.matrixAutoUpdate = false;
    return mesh;
  }

  const UP = new THREE.Vector3(0, 1, 0);
  function placeBetween(mesh, a, b) {
    const d = new THREE.Vector3().subVectors(b, a);
    const len = d.length();
    mesh.visible = len > 1e-6;
    if (!mesh.visible) return;
    const q = new THREE.Quaternion().setFromUnitVectors(UP, d.clone().divideScalar(len));
    const mid = new THREE.Vector3().addVectors(a, b).multiplyScalar(0.5);
    mesh.matrix.compose(mid, q, new THREE.Vector3(1, len, 1));
    mesh.matrixWorldNeedsUpdate = true;
  }

  function sphere(radius, colour) {
    const mat = new THREE.MeshStandardMaterial({ color: colour });
    return new THREE.Mesh(new THREE.SphereGeometry(radius, 16, 12), mat);
  }

  /** The two view frusta of the stereo pair, in the stereo frame, cut at depth. */
  function frusta(cam) {
    const group = new THREE.Group();
    const d = cam.depth_m;
    const corners = [
      [0, 0],
      [cam.width_px, 0],
      [cam.width_px, cam.height_px],
      [0, cam.height_px],
    ].map(([u, v]) => [((u - cam.u0_px) / cam.fu_px) * d, ((v - cam.v0_px) / cam.fv_px) * d, d]);
    const sides = [
      [cam.left_centre_m, COLOURS.frustumLeft, "left"],
      [cam.right_centre_m, COLOURS.frustumRight, "right"],
    ];
    for (const [c, colour, name] of sides) {
      const pts = [];
      const at = (p) => new THREE.Vector3(c[0] + p[0], c[1] + p[1], c[2] + p[2]);
      const apex = new THREE.Vector3(c[0], c[1], c[2]);
      for (let i = 0; i < 4; i++) {
        pts.push(apex, at(corners[i]), at(corners[i]), at(corners[(i + 1) % 4]));
      }
      const geo = new THREE.BufferGeometry().setFromPoints(pts);
      const lines = new THREE.LineSegments(geo, new THREE.LineBasicMaterial({ color: colour }));
      lines.name = `frustum-${name}`;
      group.add(lines);
    }
    const body = new THREE.Mesh(
      new THREE.BoxGeometry(Math.max(0.05, 1.6 * Math.abs(cam.right_centre_m[0] - cam.left_centre_m[0])), 0.06, 0.06),
      new THREE.MeshStandardMaterial({ color: 0x222222 }),
    );
    body.position.set(0, 0, -0.03);
    group.add(body);
    group.add(new THREE.AxesHelper(0.12));
    return group;
  }

  class Viewer {
    constructor(root, data) {
      this.root = root;
      this.data = data;
      this.clipIndex = 0;
      this.frame = 0;
      this.playing = false;
      this.speed = 1;
      this.canvasBox = root.querySelector(".replay-canvas");
      const width = this.canvasBox.clientWidth || 640;
      const height = Math.round(Math.min(520, Math.max(320, width * 0.62)));
      this.renderer = new THREE.WebGLRenderer({ antialias: true });
      this.renderer.setPixelRatio(1);
      this.renderer.setSize(width, height);
      this.renderer.setClearColor(0xf7f7f5);
      this.canvasBox.appendChild(this.renderer.domElement);
      this.scene = new THREE.Scene();
      this.camera = new THREE.PerspectiveCamera(40, width / height, 0.01, 100);
      this.camera.up.set(0, 0, 1);
      this.scene.add(new THREE.HemisphereLight(0xffffff, 0x888888, 2.0));
      const sun = new THREE.DirectionalLight(0xffffff, 1.5);
      sun.position.set(2, -3, 5);
      this.scene.add(sun);
      const grid = new THREE.GridHelper(6, 24, 0xbbbbbb, 0xdddddd);
      grid.rotation.x = Math.PI / 2; // the floor is the world's x-y plane (z up)
      this.scene.add(grid);
      this.scene.add(new THREE.AxesHelper(0.3));
      this.build();
      this.controls = new THREE.OrbitControls(this.camera, this.renderer.domElement);
      this.frameView();
      this.controls.addEventListener("change", () => this.render());
      this.wire();
      this.setFrame(0);
    }

    get clip() {
      return this.data.clips[this.clipIndex];
    }

    /** Everything drawn: robots, camera and frusta, markers, target, tool path. */
    build() {
      const d = this.data;
      this.links = {};
      this.joints = {};
      this.shapes = {};
      for (const name of ["camera", "tool"]) {
        const m = this.clip.links[name][0].length;
        this.links[name] = [];
        this.joints[name] = [];
        for (let i = 0; i < m; i++) {
          const j = sphere(0.045, COLOURS.joint);
          j.name = `${name}-joint-${i}`;
          this.scene.add(j);
          this.joints[name].push(j);
          if (i > 0) {
            const r = rod(0.035, COLOURS[name]);
            r.name = `${name}-link-${i}`;
            this.scene.add(r);
            this.links[name].push(r);
          }
        }
        const t = rod(0.012, COLOURS[name]);
        t.name = `${name}-tool`;
        this.scene.add(t);
        this.links[name].push(t);
        this.shapes[name] = (d.robots[name].shapes || []).map((s, i) => this.shapeMesh(s, `${name}-shape-${i}`));
        if (this.shapes[name].length) {
          // the robot's own shapes replace the solids along its chain (the tool rod stays)
          for (const r of this.links[name].slice(0, -1)) r.userData.hidden = true;
          for (const j of this.joints[name]) j.visible = false;
        }
      }
      this.toolInFlange = { camera: pose(d.robots.camera.tool_in_flange), tool: pose(d.robots.tool.tool_in_flange) };
      this.toolPoint = sphere(0.012, COLOURS.tool);
      this.toolPoint.name = "tool-point";
      this.scene.add(this.toolPoint);
      this.stereo = frusta(d.camera);
      this.stereo.name = "stereo-camera";
      this.stereo.matrixAutoUpdate = false;
      this.scene.add(this.stereo);
      this.referenceMarkers = d.references_m.map((p, i) => {
        const s = sphere(0.015, COLOURS.seenBoth);
        s.position.set(p[0], p[1], p[2]);
        s.name = `reference-${i + 1}`;
        this.scene.add(s);
        return s;
      });
      this.toolGroup = new THREE.Group();
      this.toolGroup.matrixAutoUpdate = false;
      this.toolMarkers = d.tool_markers_m.map((p, i) => {
        const s = sphere(0.01, COLOURS.seenBoth);
        s.position.set(p[0], p[1], p[2]);
        s.name = `tool-marker-${i + 1}`;
        this.toolGroup.add(s);
        return s;
      });
      this.scene.add(this.toolGroup);
      const target = pose(d.target);
      const star = new THREE.Mesh(
        new THREE.OctahedronGeometry(0.02),
        new THREE.MeshStandardMaterial({ color: COLOURS.target }),
      );
      star.name = "target";
      star.matrixAutoUpdate = false;
      star.matrix.copy(target);
      this.target = star;
      this.sceneTarget = target;
      this.scene.add(star);
      this.buildPath();
    }

    /** One of a URDF robot's shapes (a link mesh or solid), placed in a chain frame. */
    shapeMesh(s, name) {
      const geo = new THREE.BufferGeometry();
      geo.setAttribute("position", new THREE.Float32BufferAttribute(s.vertices, 3));
      geo.setIndex(s.faces);
      geo.computeVertexNormals();
      const colour = new THREE.Color(s.colour[0], s.colour[1], s.colour[2]);
      const mesh = new THREE.Mesh(geo, new THREE.MeshStandardMaterial({ color: colour, side: THREE.DoubleSide }));
      mesh.name = name;
      mesh.matrixAutoUpdate = false;
      mesh.userData = { frame: s.frame, placement: pose(s.placement), link: s.link };
      this.scene.add(mesh);
      return mesh;
    }

    /** The tool point's world position at frame k: the chain's last frame, then the tool. */
    toolAt(k) {
      const flange = this.clip.links.tool[k];
      const T = pose(flange[flange.length - 1]).multiply(this.toolInFlange.tool);
      return new THREE.Vector3().setFromMatrixPosition(T);
    }

    buildPath() {
      // a clip may have its own target (an ISO cube's pose)
      this.target.matrix.copy(this.clip.target ? pose(this.clip.target) : this.sceneTarget);
      this.target.matrixWorldNeedsUpdate = true;
      if (this.path) this.scene.remove(this.path);
      const pts = this.clip.t_s.map((_, k) => this.toolAt(k));
      const geo = new THREE.BufferGeometry().setFromPoints(pts);
      this.path = new THREE.Line(geo, new THREE.LineBasicMaterial({ color: COLOURS.path }));
      this.path.name = "tool-path";
      this.scene.add(this.path);
    }

    /** Look at everything from an oblique view (the orbit's start). */
    frameView() {
      const box = new THREE.Box3();
      for (const name of ["camera", "tool"]) for (const j of this.joints[name]) box.expandByObject(j);
      for (const r of this.referenceMarkers) box.expandByObject(r);
      this.updateFrame(0);
      for (const name of ["camera", "tool"]) for (const j of this.joints[name]) box.expandByObject(j);
      const centre = box.getCenter(new THREE.Vector3());
      const size = box.getSize(new THREE.Vector3()).length();
      this.camera.position.set(centre.x + 0.25 * size, centre.y - 0.9 * size, centre.z + 0.5 * size);
      this.controls.target.copy(centre);
      this.controls.update();
    }

    updateFrame(k) {
      const c = this.clip;
      for (const name of ["camera", "tool"]) {
        const frames = c.links[name][k];
        const pts = frames.map(origin);
        pts.forEach((p, i) => this.joints[name][i].position.copy(p));
        for (let i = 1; i < pts.length; i++) placeBetween(this.links[name][i - 1], pts[i - 1], pts[i]);
        const tip = new THREE.Vector3().setFromMatrixPosition(
          pose(frames[frames.length - 1]).multiply(this.toolInFlange[name]),
        );
        placeBetween(this.links[name][pts.length - 1], pts[pts.length - 1], tip);
        for (const r of this.links[name]) if (r.userData.hidden) r.visible = false;
        for (const m of this.shapes[name]) {
          m.matrix.multiplyMatrices(pose(frames[m.userData.frame]), m.userData.placement);
          m.matrixWorldNeedsUpdate = true;
        }
      }
      const T_tool = pose(c.links.tool[k][c.links.tool[k].length - 1]).multiply(this.toolInFlange.tool);
      this.toolPoint.position.setFromMatrixPosition(T_tool);
      this.toolGroup.matrix.copy(T_tool);
      this.toolGroup.matrixWorldNeedsUpdate = true;
      this.stereo.matrix.copy(pose(c.camera_pose[k]));
      this.stereo.matrixWorldNeedsUpdate = true;
      c.reference_seen[k].forEach((f, i) => {
        this.referenceMarkers[i].material.color.setHex(seenColour(f));
        this.referenceMarkers[i].userData.seen = f;
      });
      c.tool_seen[k].forEach((f, i) => {
        this.toolMarkers[i].material.color.setHex(seenColour(f));
        this.toolMarkers[i].userData.seen = f;
      });
      this.path.geometry.setDrawRange(0, k + 1);
      this.scene.updateMatrixWorld(true);
    }

    /** Show frame k (0 .. K-1): move everything, colour the markers, render. */
    setFrame(k) {
      const K = this.clip.t_s.length;
      this.frame = Math.max(0, Math.min(K - 1, Math.round(k)));
      this.updateFrame(this.frame);
      this.slider.value = String(this.frame);
      const t = this.clip.t_s[this.frame];
      const phase = this.clip.phases.find((p) => t <= p.t1_s + 1e-9) || this.clip.phases[this.clip.phases.length - 1];
      const flag = this.clip.tool_in_view[this.frame];
      const inView = flag === null ? "" : flag ? " \u00b7 tool in view" : " \u00b7 tool out of view";
      this.label.textContent = `t = ${t.toFixed(3)} s \u00b7 ${phase ? phase.name : ""}${inView}`;
      this.render();
    }

    /** Show the last frame at or before t (s). */
    setTime(t) {
      const ts = this.clip.t_s;
      let k = 0;
      while (k + 1 < ts.length && ts[k + 1] <= t) k++;
      this.setFrame(k);
    }

    render() {
      this.renderer.render(this.scene, this.camera);
    }

    /** Screen position (px, from the canvas's top left) of a world point. */
    project(x, y, z) {
      const v = new THREE.Vector3(x, y, z).project(this.camera);
      const el = this.renderer.domElement;
      return [((v.x + 1) / 2) * el.width, ((1 - v.y) / 2) * el.height];
    }

    wire() {
      const q = (s) => this.root.querySelector(s);
      this.slider = q(".replay-slider");
      this.label = q(".replay-time");
      this.button = q(".replay-play");
      this.slider.max = String(this.clip.t_s.length - 1);
      this.slider.addEventListener("input", () => {
        this.pause();
        this.setFrame(Number(this.slider.value));
      });
      this.button.addEventListener("click", () => (this.playing ? this.pause() : this.play()));
      q(".replay-speed").addEventListener("change", (e) => (this.speed = Number(e.target.value)));
      const select = q(".replay-clip");
      if (select) {
        select.addEventListener("change", () => {
          this.pause();
          this.clipIndex = Number(select.value);
          this.slider.max = String(this.clip.t_s.length - 1);
          this.buildPath();
          this.setFrame(0);
        });
      }
      for (const img of this.root.querySelectorAll("[data-replay-t]")) {
        img.addEventListener("click", () => {
          this.pause();
          this.setTime(Number(img.dataset.replayT));
        });
      }
    }

    play() {
      if (this.frame >= this.clip.t_s.length - 1) this.setFrame(0);
      this.playing = true;
      this.button.textContent = "pause";
      let last = performance.now();
      let acc = 0;
      const step = (now) => {
        if (!this.playing) return;
        acc += ((now - last) / 1000) * FPS * this.speed;
        last = now;
        if (acc >= 1) {
          const n = Math.floor(acc);
          acc -= n;
          this.setFrame(this.frame + n);
        }
        if (this.frame >= this.clip.t_s.length - 1) return this.pause();
        requestAnimationFrame(step);
      };
      requestAnimationFrame(step);
    }

    pause() {
      this.playing = false;
      this.button.textContent = "play";
    }
  }

  function start() {
    const viewers = [];
    for (const root of document.querySelectorAll(".replay[data-replay]")) {
      const data = JSON.parse(document.getElementById(root.dataset.replay).textContent);
      try {
        viewers.push(new Viewer(root, data));
      } catch (err) {
        // no WebGL here (an old browser, or one without a GPU or its software stand-in)
        root.querySelector(".replay-canvas").textContent =
          `The 3-D replay needs WebGL, which this browser did not give (${err.message}).`;
      }
    }
    window.servocellReplay = { viewers };
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
