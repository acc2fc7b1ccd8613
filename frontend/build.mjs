// Builds the viewer into python/voxray/viewer/static/ (shipped inside the Python package):
//   viewer.js  (the page of `voxray view`, an IIFE)   widget.js (the anywidget ESM of voxray.Viewer)
//   viewer.css, index.html (copied)                    build-info.json (hash of the sources)
// Type-checks with tsc first. Run: npm ci && npm run build  (make frontend does both).
import { build } from "esbuild";
import { createHash } from "node:crypto";
import { execFileSync } from "node:child_process";
import { copyFileSync, mkdirSync, readFileSync, readdirSync, writeFileSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const src = join(here, "src");
const out = join(here, "..", "python", "voxray", "viewer", "static");
mkdirSync(out, { recursive: true });

execFileSync(process.execPath, [join(here, "node_modules", "typescript", "bin", "tsc"), "--noEmit", "-p", here], {
  stdio: "inherit",
});

const common = { bundle: true, target: "es2020", legalComments: "none", logLevel: "warning" };
await build({ ...common, entryPoints: [join(src, "main.ts")], outfile: join(out, "viewer.js"), format: "iife" });
await build({ ...common, entryPoints: [join(src, "widget.ts")], outfile: join(out, "widget.js"), format: "esm" });
copyFileSync(join(src, "viewer.css"), join(out, "viewer.css"));
copyFileSync(join(src, "index.html"), join(out, "index.html"));

// The hash of everything the assets are built from: tests/test_viewer.py checks that the committed
// assets match the sources (python/voxray/viewer/sources_hash, the same recipe).
const files = ["package.json", "package-lock.json", "tsconfig.json", "build.mjs",
  ...readdirSync(src).sort().map((f) => `src/${f}`)];
const hash = createHash("sha256");
for (const f of files) {
  hash.update(f + "\n");
  hash.update(readFileSync(join(here, f)).toString("utf8").replace(/\r\n/g, "\n"));
  hash.update("\n");
}
writeFileSync(join(out, "build-info.json"), JSON.stringify({ sources_sha256: hash.digest("hex"), files }, null, 2) + "\n");
console.log(`viewer assets built into ${out}`);
