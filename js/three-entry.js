// The parts of three.js the report's 3-D replay uses, bundled by `make js` into one
// script that defines window.THREE (src/servocell/report/vendor/three.bundle.js).
export * from "three";
export { OrbitControls } from "three/addons/controls/OrbitControls.js";
