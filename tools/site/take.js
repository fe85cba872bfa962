// The take viewer of take.html: plays take.glb (embedded as base64 by take.glb.js, since Chromium refuses
// fetch() on file:// pages) with three.js (vendor/three/three.bundle.js, a classic script: file:// pages
// cannot load ES modules). Play/pause, scrubber, speed, orbit camera, bones on/off.
// window.closecapViewer is the page's handle for scripts and tests: ready, duration, time(), setTime(t),
// play(), pause(), playing(), render(), setSize(w, h).
// window.closecapSetTime(t) (tools/clients/render_previews.js): pauses, shows time t and returns a promise
// resolved once that frame has been rendered (after the next animation frame), so a script can read the
// canvas deterministically: the frame depends on t only, never on the wall clock.
(function () {
  'use strict';
  var statusEl = document.getElementById('viewer-status');
  function fail(msg) {
    statusEl.textContent = msg;
    window.closecapViewer = { ready: false, error: msg };
    console.error('closecap viewer: ' + msg);
  }
  if (!window.THREE || !window.THREE.GLTFLoader) return fail('three.js did not load (vendor/three/three.bundle.js)');
  if (!window.CLOSECAP_GLB_BASE64) return fail('take.glb.js did not load');
  var THREE = window.THREE;

  var viewport = document.getElementById('viewport');
  var canvas = document.getElementById('canvas');
  var playButton = document.getElementById('play');
  var scrub = document.getElementById('scrub');
  var timeEl = document.getElementById('time');
  var speedEl = document.getElementById('speed');
  var bonesEl = document.getElementById('bones');

  var renderer;
  try {
    renderer = new THREE.WebGLRenderer({ canvas: canvas, antialias: true, preserveDrawingBuffer: true });
  } catch (e) {
    return fail('WebGL is not available: ' + e.message);
  }
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  var scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf3f3f3);
  var camera = new THREE.PerspectiveCamera(40, 4 / 3, 0.01, 200);
  var controls = new THREE.OrbitControls(camera, canvas);
  controls.enableDamping = false;
  scene.add(new THREE.HemisphereLight(0xffffff, 0x707070, 2.2));
  var sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(1.5, 3, 2);
  scene.add(sun);

  var mixer = null, duration = 0, t = 0, playing = true, last = null, helper = null;

  var fixedSize = null;  // [w, h] in CSS pixels at pixel ratio 1 (setSize), else the viewport's size
  function resize() {
    if (fixedSize) {
      renderer.setPixelRatio(1);
      renderer.setSize(fixedSize[0], fixedSize[1], false);
      camera.aspect = fixedSize[0] / fixedSize[1];
      camera.updateProjectionMatrix();
      return;
    }
    var w = viewport.clientWidth, h = viewport.clientHeight;
    if (!w || !h) return;
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  }
  function showTime() {
    timeEl.textContent = t.toFixed(3) + ' s';
    scrub.value = String(t);
  }
  function setTime(s) {
    t = Math.max(0, Math.min(duration, Number(s) || 0));
    if (mixer) mixer.setTime(t);
    showTime();
    render();
  }
  function render() {
    controls.update();
    renderer.render(scene, camera);
  }
  function setPlaying(p) {
    playing = p;
    playButton.textContent = p ? 'Pause' : 'Play';
    last = null;
  }
  function tick(now) {
    if (playing && mixer && duration > 0) {
      if (last !== null) {
        t += (now - last) / 1000 * Number(speedEl.value);
        if (t > duration) t = t % duration;
        mixer.setTime(t);
        showTime();
      }
      last = now;
    }
    render();
    requestAnimationFrame(tick);
  }

  // Frames the camera on the whole take: the scene's bounds sampled over the animation.
  function frame(root) {
    var box = new THREE.Box3();
    var n = duration > 0 ? 6 : 1;
    for (var i = 0; i < n; i++) {
      if (mixer) mixer.setTime(duration * i / Math.max(1, n - 1));
      root.updateMatrixWorld(true);
      box.union(new THREE.Box3().setFromObject(root, true));
    }
    if (mixer) mixer.setTime(0);
    if (box.isEmpty()) box.set(new THREE.Vector3(-1, 0, -1), new THREE.Vector3(1, 2, 1));
    var centre = box.getCenter(new THREE.Vector3());
    var radius = Math.max(0.05, box.getSize(new THREE.Vector3()).length() / 2);
    var dist = radius / Math.sin(THREE.MathUtils.degToRad(camera.fov / 2));
    camera.position.set(centre.x + dist * 0.55, centre.y + dist * 0.45, centre.z + dist * 0.7);
    camera.near = dist / 100;
    camera.far = dist * 100;
    camera.updateProjectionMatrix();
    controls.target.copy(centre);
    var grid = new THREE.GridHelper(Math.max(1, Math.ceil(radius * 4)), 20, 0x999999, 0xcccccc);
    grid.position.y = Math.min(0, box.min.y);
    scene.add(grid);
  }

  function decode(b64) {
    var bin = atob(b64);
    var bytes = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return bytes.buffer;
  }

  window.addEventListener('resize', resize);
  resize();
  function onError(err) {
    fail('take.glb could not be read: ' + (err && err.message ? err.message : err));
  }
  var bytes;
  try {
    bytes = decode(window.CLOSECAP_GLB_BASE64);
  } catch (e) {
    return onError(e);
  }
  // parse() reports most errors through onError, but throws on some malformed binaries.
  try {
    new THREE.GLTFLoader().parse(bytes, '', onLoad, onError);
  } catch (e) {
    onError(e);
  }

  function onLoad(gltf) {
    scene.add(gltf.scene);
    mixer = new THREE.AnimationMixer(gltf.scene);
    gltf.animations.forEach(function (clip) {
      mixer.clipAction(clip).play();
      duration = Math.max(duration, clip.duration);
    });
    helper = new THREE.SkeletonHelper(gltf.scene);
    helper.visible = bonesEl.checked;
    scene.add(helper);
    frame(gltf.scene);
    scrub.max = String(duration);
    setTime(0);
    statusEl.textContent = '';
    playButton.addEventListener('click', function () { setPlaying(!playing); });
    scrub.addEventListener('input', function () { setPlaying(false); setTime(scrub.value); });
    speedEl.addEventListener('change', function () { last = null; });
    bonesEl.addEventListener('change', function () { helper.visible = bonesEl.checked; render(); });
    window.closecapViewer = {
      ready: true,
      duration: duration,
      clips: gltf.animations.length,
      time: function () { return t; },
      setTime: setTime,
      play: function () { setPlaying(true); },
      pause: function () { setPlaying(false); },
      playing: function () { return playing; },
      render: render,
      // A fixed drawing-buffer size (pixels, device pixel ratio 1), e.g. 320 x 240 for previews.
      setSize: function (w, h) {
        fixedSize = [Math.round(w), Math.round(h)];
        viewport.style.width = fixedSize[0] + 'px';
        viewport.style.height = fixedSize[1] + 'px';
        resize();
        render();
      }
    };
    window.closecapSetTime = function (s) {
      setPlaying(false);
      setTime(s);
      return new Promise(function (resolve) {
        requestAnimationFrame(function () {
          render();
          resolve(t);
        });
      });
    };
    requestAnimationFrame(tick);
  }
})();
