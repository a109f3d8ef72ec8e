// The page's data: one JSON block written by `viewplan view` (viewplan/viewer.py), arrays in base64.

function bytes(b64) {
  const text = atob(b64);
  const out = new Uint8Array(text.length);
  for (let i = 0; i < text.length; i++) out[i] = text.charCodeAt(i);
  return out.buffer;
}

export function readData(element) {
  const d = JSON.parse(element.textContent);
  const f32 = (key) => new Float32Array(bytes(d[key]));
  const u32 = (key) => new Uint32Array(bytes(d[key]));
  return {
    ...d,
    positions: f32("positions"),
    faces: u32("faces"),
    coverable: new Uint8Array(bytes(d.coverable)),
    viewFaces: u32("view_faces"),
    viewOffsets: u32("view_offsets"),
    candidates: f32("candidates"),
  };
}

// Per face: its area, and which selected views (by position in the plan) see it.
export function faceTables(data) {
  const n = data.faces.length / 3;
  const area = new Float64Array(n);
  const p = data.positions;
  for (let f = 0; f < n; f++) {
    const [a, b, c] = [data.faces[3 * f], data.faces[3 * f + 1], data.faces[3 * f + 2]];
    const u = [p[3 * b] - p[3 * a], p[3 * b + 1] - p[3 * a + 1], p[3 * b + 2] - p[3 * a + 2]];
    const v = [p[3 * c] - p[3 * a], p[3 * c + 1] - p[3 * a + 1], p[3 * c + 2] - p[3 * a + 2]];
    const x = u[1] * v[2] - u[2] * v[1], y = u[2] * v[0] - u[0] * v[2], z = u[0] * v[1] - u[1] * v[0];
    area[f] = 0.5 * Math.sqrt(x * x + y * y + z * z);
  }
  const count = new Uint16Array(n);
  const seenBy = Array.from({ length: n }, () => []);
  for (let k = 0; k < data.views.length; k++) {
    for (let i = data.viewOffsets[k]; i < data.viewOffsets[k + 1]; i++) {
      const f = data.viewFaces[i];
      count[f] += 1;
      seenBy[f].push(k);
    }
  }
  let coverableArea = 0, nCoverable = 0;
  for (let f = 0; f < n; f++) {
    if (data.coverable[f]) {
      coverableArea += area[f];
      nCoverable += 1;
    }
  }
  return { n, area, count, seenBy, coverableArea, nCoverable };
}

// Relative coverage of the first k views of the plan: A(covered) / A(coverable).
export function coverageAfter(data, tables, k) {
  const covered = new Uint8Array(tables.n);
  let a = 0, count = 0;
  for (let j = 0; j < k; j++) {
    for (let i = data.viewOffsets[j]; i < data.viewOffsets[j + 1]; i++) {
      const f = data.viewFaces[i];
      if (!covered[f]) {
        covered[f] = 1;
        a += tables.area[f];
        count += data.coverable[f];
      }
    }
  }
  // as viewplan.coverage.relative: exactly 1 once every coverable face is covered, below 1 before
  const coverage = count === tables.nCoverable ? 1 : Math.min(a / tables.coverableArea, 1 - 1e-16);
  return { covered, coverage: tables.coverableArea > 0 ? coverage : 0 };
}
