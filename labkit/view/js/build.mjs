// Bundles three.js, its OrbitControls and viewer.js into ../static/viewer.min.js (one
// minified IIFE that defines globalThis.labkitView) and records what went in.
//   cd labkit/view/js && npm ci && npm run build
import { build } from 'esbuild';
import { createHash } from 'node:crypto';
import { readFileSync, writeFileSync, copyFileSync } from 'node:fs';

const out = new URL('../static/viewer.min.js', import.meta.url);
await build({
  entryPoints: [new URL('./viewer.js', import.meta.url).pathname],
  bundle: true, minify: true, format: 'iife', globalName: 'labkitView', target: 'es2020',
  legalComments: 'none', outfile: out.pathname,
  banner: { js: '/* labkit.view viewer; includes three.js (MIT License, Copyright 2010-2026 three.js authors): see LICENSE.three.txt */' },
});
const sha = (p) => createHash('sha256').update(readFileSync(p)).digest('hex');
const three = JSON.parse(readFileSync(new URL('./node_modules/three/package.json', import.meta.url)));
const esbuild = JSON.parse(readFileSync(new URL('./node_modules/esbuild/package.json', import.meta.url)));
const lock = JSON.parse(readFileSync(new URL('./package-lock.json', import.meta.url)));
copyFileSync(new URL('./node_modules/three/LICENSE', import.meta.url), new URL('../static/LICENSE.three.txt', import.meta.url));
const files = ['build/three.core.js', 'build/three.module.js', 'examples/jsm/controls/OrbitControls.js'];
const vendor = {
  bundle: 'viewer.min.js',
  bundle_sha256: sha(out),
  source_sha256: sha(new URL('./viewer.js', import.meta.url)),
  three: {
    version: three.version, license: three.license,
    tarball: `https://registry.npmjs.org/three/-/three-${three.version}.tgz`,
    integrity: lock.packages['node_modules/three'].integrity,
    files_sha256: Object.fromEntries(files.map(f => [f, sha(new URL('./node_modules/three/' + f, import.meta.url))])),
  },
  esbuild: esbuild.version,
};
writeFileSync(new URL('../static/VENDOR.json', import.meta.url), JSON.stringify(vendor, null, 2) + '\n');
console.log(`viewer.min.js ${readFileSync(out).length} bytes, three ${three.version}`);
