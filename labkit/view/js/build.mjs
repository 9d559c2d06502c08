// Bundles three.js, its OrbitControls and viewer.js into ../static/viewer.min.js (one
// minified IIFE that defines globalThis.labkitView) and records what went in.
//   node labkit/view/js/build.mjs        (from the repository root; needs Node.js and npm)
// The npm packages (package-lock.json pins them) are installed under build/view-js/, outside
// the labkit package, so they never ship with it.
import { execFileSync } from 'node:child_process';
import { createHash } from 'node:crypto';
import { copyFileSync, mkdirSync, readFileSync, writeFileSync } from 'node:fs';

const here = new URL('./', import.meta.url);
const work = new URL('../../../build/view-js/', import.meta.url);
mkdirSync(work, { recursive: true });
for (const f of ['package.json', 'package-lock.json']) copyFileSync(new URL(f, here), new URL(f, work));
execFileSync('npm', ['ci', '--no-audit', '--no-fund'], { cwd: work.pathname, stdio: 'inherit' });
const modules = new URL('node_modules/', work);
const { build } = await import(new URL('esbuild/lib/main.js', modules).href);

const out = new URL('../static/viewer.min.js', import.meta.url);
await build({
  entryPoints: [new URL('./viewer.js', import.meta.url).pathname],
  bundle: true, minify: true, format: 'iife', globalName: 'labkitView', target: 'es2020',
  legalComments: 'none', outfile: out.pathname, nodePaths: [modules.pathname],
  banner: { js: '/* labkit.view viewer; includes three.js (MIT License, Copyright 2010-2026 three.js authors): see LICENSE.three.txt */' },
});
const sha = (p) => createHash('sha256').update(readFileSync(p)).digest('hex');
const three = JSON.parse(readFileSync(new URL('three/package.json', modules)));
const esbuild = JSON.parse(readFileSync(new URL('esbuild/package.json', modules)));
const lock = JSON.parse(readFileSync(new URL('./package-lock.json', import.meta.url)));
copyFileSync(new URL('three/LICENSE', modules), new URL('../static/LICENSE.three.txt', import.meta.url));
const files = ['build/three.core.js', 'build/three.module.js', 'examples/jsm/controls/OrbitControls.js'];
const vendor = {
  bundle: 'viewer.min.js',
  bundle_sha256: sha(out),
  source_sha256: sha(new URL('./viewer.js', import.meta.url)),
  three: {
    version: three.version, license: three.license,
    tarball: `https://registry.npmjs.org/three/-/three-${three.version}.tgz`,
    integrity: lock.packages['node_modules/three'].integrity,
    files_sha256: Object.fromEntries(files.map(f => [f, sha(new URL('three/' + f, modules))])),
  },
  esbuild: esbuild.version,
};
writeFileSync(new URL('../static/VENDOR.json', import.meta.url), JSON.stringify(vendor, null, 2) + '\n');
console.log(`viewer.min.js ${readFileSync(out).length} bytes, three ${three.version}`);
