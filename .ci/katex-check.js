// Parses every formula of the built docs with KaTeX, as docs.rs renders them
// (docs/katex-header.html): ```math blocks in display mode, $`...`$ inline.
// Usage: node .ci/katex-check.js target/doc   (needs the katex package on NODE_PATH)
const katex = require('katex');
const fs = require('fs');
const path = require('path');
const root = process.argv[2];
const unescape = s => s.replace(/&lt;/g,'<').replace(/&gt;/g,'>').replace(/&quot;/g,'"').replace(/&#39;/g,"'").replace(/&amp;/g,'&');
let n = 0, bad = 0;
const seen = new Set();
function walk(d) {
  for (const f of fs.readdirSync(d)) {
    const p = path.join(d, f);
    if (fs.statSync(p).isDirectory()) walk(p);
    else if (p.endsWith('.html')) {
      const h = fs.readFileSync(p, 'utf8');
      const items = [];
      for (const m of h.matchAll(/<pre class="language-math"><code>([\s\S]*?)<\/code><\/pre>/g)) items.push([m[1], true]);
      for (const m of h.matchAll(/\$<code>([\s\S]*?)<\/code>\$/g)) items.push([m[1], false]);
      for (const [src, display] of items) {
        const tex = unescape(src);
        if (seen.has(tex)) continue;
        seen.add(tex); n++;
        try { katex.renderToString(tex, {displayMode: display, throwOnError: true}); }
        catch (e) { bad++; console.log(p + ': ' + e.message); }
      }
    }
  }
}
walk(root);
console.log(`${n} distinct formulas, ${bad} failed`);
process.exit(bad ? 1 : 0);
