// The WebGL2 side: parse a DDS (dds.js) or KTX2 (ktx-parse) cube map, upload every face and level
// with texImage2D in its own GPU format, and read every texel back through textureLod in a
// fragment shader rendering into an RGBA32F framebuffer.
import { read as readKTX2 } from 'ktx-parse';
import { parseDDS, DXGI } from '/dds.js';

const gl = document.getElementById('c').getContext('webgl2', { antialias: false });
if (!gl) throw new Error('no WebGL2 context');
if (!gl.getExtension('EXT_color_buffer_float')) throw new Error('no EXT_color_buffer_float');
const floatLinear = !!gl.getExtension('OES_texture_float_linear');  // trilinear RGBA32F
const bptc = gl.getExtension('EXT_texture_compression_bptc');  // BC6H (null when the GPU lacks it)

// GPU upload parameters per format: [internalformat, format, type, typed-array constructor]
const G = gl;
const UPLOAD = {
  rgba16f: [G.RGBA16F, G.RGBA, G.HALF_FLOAT, Uint16Array],
  rgba32f: [G.RGBA32F, G.RGBA, G.FLOAT, Float32Array],
  rgb10a2: [G.RGB10_A2, G.RGBA, G.UNSIGNED_INT_2_10_10_10_REV, Uint32Array],
  rgba8: [G.RGBA8, G.RGBA, G.UNSIGNED_BYTE, Uint8Array],
  srgb8a8: [G.SRGB8_ALPHA8, G.RGBA, G.UNSIGNED_BYTE, Uint8Array],
  rgb9e5: [G.RGB9_E5, G.RGB, G.UNSIGNED_INT_5_9_9_9_REV, Uint32Array],
  r11g11b10f: [G.R11F_G11F_B10F, G.RGB, G.UNSIGNED_INT_10F_11F_11F_REV, Uint32Array],
  r8: [G.R8, G.RED, G.UNSIGNED_BYTE, Uint8Array],
};
// Block-compressed formats, uploaded with compressedTexSubImage2D: [internalformat]
const COMPRESSED = bptc ? { bc6h: [bptc.COMPRESSED_RGB_BPTC_UNSIGNED_FLOAT_EXT] } : {};
// VkFormat -> upload key (Vulkan enum values)
const VK = { 97: 'rgba16f', 109: 'rgba32f', 64: 'rgb10a2', 37: 'rgba8', 43: 'srgb8a8', 123: 'rgb9e5', 122: 'r11g11b10f', 9: 'r8', 143: 'bc6h' };
const DX = {
  [DXGI.R16G16B16A16_FLOAT]: 'rgba16f', [DXGI.R32G32B32A32_FLOAT]: 'rgba32f',
  [DXGI.R10G10B10A2_UNORM]: 'rgb10a2', [DXGI.R8G8B8A8_UNORM]: 'rgba8',
  [DXGI.R8G8B8A8_UNORM_SRGB]: 'srgb8a8', [DXGI.R9G9B9E5_SHAREDEXP]: 'rgb9e5', [DXGI.R8_UNORM]: 'r8',
  [DXGI.BC6H_UF16]: 'bc6h',
  [DXGI.R11G11B10_FLOAT]: 'r11g11b10f',
};

function compile(type, src) {
  const s = gl.createShader(type);
  gl.shaderSource(s, src);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error('shader: ' + gl.getShaderInfoLog(s) + '\n' + src);
  return s;
}
function program(fsSrc) {
  const p = gl.createProgram();
  gl.attachShader(p, compile(gl.VERTEX_SHADER, `#version 300 es
    void main() {
      vec2 corner = vec2(float((gl_VertexID & 1) << 2), float((gl_VertexID & 2) << 1)) - 1.0;
      gl_Position = vec4(corner, 0.0, 1.0);
    }`));
  gl.attachShader(p, compile(gl.FRAGMENT_SHADER, fsSrc));
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error('link: ' + gl.getProgramInfoLog(p));
  return p;
}

// One pixel per texel of level k of an n-texel cube: x = face * m + i, y = j with m = max(n >> k, 1).
// The direction of face f texel (i, j) is c + s u + t v with s = 2 (i + 0.5) / m - 1,
// t = 2 (j + 0.5) / m - 1 and (c, u, v) = axes[f], uploaded from cubebake.cubemap.FACE_AXES by the
// caller. `prelude` is pasted before main (e.g. cubebake's GLSL include); `expr` is the colour.
function gridShader(prelude, expr) {
  return `#version 300 es
precision highp float;
precision highp int;
uniform highp samplerCube cube;
uniform highp samplerCube cube2;
uniform float lod;
uniform float s_param;
uniform int m;
uniform vec3 axes[18];
out vec4 color;
${prelude}
void main() {
  ivec2 p = ivec2(gl_FragCoord.xy);
  int face = p.x / m;
  int i = p.x - face * m;
  float s = 2.0 * (float(i) + 0.5) / float(m) - 1.0;
  float t = 2.0 * (float(p.y) + 0.5) / float(m) - 1.0;
  vec3 dir = axes[3 * face] + s * axes[3 * face + 1] + t * axes[3 * face + 2];
  color = ${expr};
}`;
}
const programs = new Map();
function gridProgram(prelude, expr) {
  const key = prelude + '\u0000' + expr;
  if (!programs.has(key)) programs.set(key, program(gridShader(prelude, expr)));
  return programs.get(key);
}

function renderTarget(width, height) {
  const fb = gl.createFramebuffer();
  const rb = gl.createRenderbuffer();
  gl.bindRenderbuffer(gl.RENDERBUFFER, rb);
  gl.renderbufferStorage(gl.RENDERBUFFER, gl.RGBA32F, width, height);
  gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
  gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.RENDERBUFFER, rb);
  if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE) throw new Error('RGBA32F framebuffer incomplete');
  return { fb, rb, width, height };
}
function readTarget(target) {
  const out = new Float32Array(target.width * target.height * 4);
  gl.readPixels(0, 0, target.width, target.height, gl.RGBA, gl.FLOAT, out);
  gl.deleteFramebuffer(target.fb);
  gl.deleteRenderbuffer(target.rb);
  return out;
}
function toBase64(typed) {
  const bytes = new Uint8Array(typed.buffer, typed.byteOffset, typed.byteLength);
  let s = '';
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  return btoa(s);
}
function glCheck(what) {
  const e = gl.getError();
  if (e !== gl.NO_ERROR) throw new Error(`${what}: GL error 0x${e.toString(16)}`);
}

// images[face][level]: Uint8Array of tightly packed rows in the upload format of `key`.
function uploadCube(key, size, mipCount, images) {
  if (key === 'bc6h' && !COMPRESSED.bc6h) throw new Error('no EXT_texture_compression_bptc');
  const [internal, format, type, Ctor] = UPLOAD[key] || COMPRESSED[key];
  const tex = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_CUBE_MAP, tex);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
  gl.texStorage2D(gl.TEXTURE_CUBE_MAP, mipCount, internal, size, size);
  glCheck(`texStorage2D ${key} ${size} x ${mipCount}`);
  for (let m = 0; m < mipCount; m++) {
    const n = Math.max(1, size >> m);
    for (let f = 0; f < 6; f++) {
      const bytes = images[f][m];
      if (COMPRESSED[key]) {  // the blocks as they are; 1 x 1 and 2 x 2 levels are one block
        gl.compressedTexSubImage2D(gl.TEXTURE_CUBE_MAP_POSITIVE_X + f, m, 0, 0, n, n, internal, bytes);
        glCheck(`compressedTexSubImage2D ${key} face ${f} level ${m}`);
        continue;
      }
      const copy = bytes.slice();  // aligned copy for the typed view
      const data = new Ctor(copy.buffer, 0, copy.byteLength / Ctor.BYTES_PER_ELEMENT);
      gl.texSubImage2D(gl.TEXTURE_CUBE_MAP_POSITIVE_X + f, m, 0, 0, n, n, format, type, data);
      glCheck(`texSubImage2D ${key} face ${f} level ${m}`);
    }
  }
  gl.texParameteri(gl.TEXTURE_CUBE_MAP, gl.TEXTURE_MIN_FILTER, gl.NEAREST_MIPMAP_NEAREST);
  gl.texParameteri(gl.TEXTURE_CUBE_MAP, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
  gl.texParameteri(gl.TEXTURE_CUBE_MAP, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
  gl.texParameteri(gl.TEXTURE_CUBE_MAP, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
  gl.texParameteri(gl.TEXTURE_CUBE_MAP, gl.TEXTURE_BASE_LEVEL, 0);
  gl.texParameteri(gl.TEXTURE_CUBE_MAP, gl.TEXTURE_MAX_LEVEL, mipCount - 1);
  return tex;
}

// Render the level-k grid of an n-texel cube with the given program and textures; returns the
// RGBA32F pixels as base64, rows j, columns face * m + i.
function renderGrid(prog, textures, n, k, uniforms, axes, gridSize, vec4s) {
  const m = gridSize || Math.max(1, n >> k);
  gl.useProgram(prog);
  gl.uniform1i(gl.getUniformLocation(prog, 'cube'), 0);
  gl.uniform1i(gl.getUniformLocation(prog, 'cube2'), 1);
  // Programs from other front ends (HLSL through SPIR-V) name their samplers themselves: a cube
  // sampler whose name mentions cube2 goes on unit 1, any other on unit 0.
  for (let u = 0, count = gl.getProgramParameter(prog, gl.ACTIVE_UNIFORMS); u < count; u++) {
    const info = gl.getActiveUniform(prog, u);
    if (info.type === gl.SAMPLER_CUBE) {
      gl.uniform1i(gl.getUniformLocation(prog, info.name), info.name.includes('cube2') ? 1 : 0);
    }
  }
  for (const [name, values] of Object.entries(vec4s || {})) {
    const loc = gl.getUniformLocation(prog, name);
    if (!loc) throw new Error(`program has no uniform ${name}`);
    gl.uniform4fv(loc, new Float32Array(values));
  }
  gl.uniform3fv(gl.getUniformLocation(prog, 'axes'), new Float32Array(axes));
  gl.uniform1i(gl.getUniformLocation(prog, 'm'), m);
  gl.uniform1f(gl.getUniformLocation(prog, 'lod'), uniforms.lod ?? k);
  gl.uniform1f(gl.getUniformLocation(prog, 's_param'), uniforms.s ?? 0);
  for (let u = 0; u < 2; u++) {
    gl.activeTexture(gl.TEXTURE0 + u);
    gl.bindTexture(gl.TEXTURE_CUBE_MAP, textures[u] || null);
  }
  const target = renderTarget(6 * m, m);
  gl.viewport(0, 0, 6 * m, m);
  gl.drawArrays(gl.TRIANGLES, 0, 3);
  glCheck(`draw grid level ${k}`);
  return { size: m, rgba: toBase64(readTarget(target)) };
}

function sampleEveryTexel(tex, size, mipCount, axes) {
  const prog = gridProgram('', 'textureLod(cube, dir, lod)');
  const levels = [];
  for (let k = 0; k < mipCount; k++) levels.push(renderGrid(prog, [tex], size, k, { lod: k }, axes));
  return levels;
}

// Legacy DDS: expand 8-bit channels found by masks to RGBA8 (missing alpha = 255).
function expandLegacy(format, bytes) {
  const count = bytes.length / format.bytes;
  if (format.luminance && format.shifts[3] < 0) {
    const out = new Uint8Array(count);
    for (let k = 0; k < count; k++) out[k] = bytes[k * format.bytes + format.shifts[0]];
    return ['r8', out];
  }
  const out = new Uint8Array(count * 4);
  for (let k = 0; k < count; k++) {
    for (let c = 0; c < 4; c++) {
      const s = format.shifts[c];
      out[4 * k + c] = s < 0 ? 255 : bytes[k * format.bytes + s];
    }
  }
  return ['rgba8', out];
}

const loaded = new Map();
window.sampleFile = async function sampleFile(id, url, container, axes) {
  const buffer = await (await fetch(url)).arrayBuffer();
  let key, size, mipCount, images, info;
  if (container === 'dds') {
    const dds = parseDDS(buffer);
    if (dds.faces !== 6) throw new Error(`DDS is not a single cube map (${dds.faces} faces)`);
    if (dds.width !== dds.height) throw new Error('DDS cube faces are not square');
    size = dds.width;
    mipCount = dds.mipCount;
    if (dds.format.legacy) {
      images = dds.images.map((levels) => levels.map((b) => expandLegacy(dds.format, b)[1]));
      key = expandLegacy(dds.format, dds.images[0][0])[0];
    } else {
      key = DX[dds.format.dxgi];
      images = dds.images;
    }
    info = { header: dds.header, dx10: dds.dx10, trailingBytes: dds.trailingBytes, key };
  } else {
    const ktx = readKTX2(new Uint8Array(buffer));
    if (ktx.faceCount !== 6) throw new Error(`KTX2 faceCount ${ktx.faceCount}`);
    if (ktx.supercompressionScheme !== 0) throw new Error('supercompressed KTX2');
    key = VK[ktx.vkFormat];
    if (!key) throw new Error(`unsupported vkFormat ${ktx.vkFormat}`);
    size = ktx.pixelWidth;
    mipCount = ktx.levelCount;
    // Level data: for each level, the faces +X -X +Y -Y +Z -Z one after the other.
    images = [0, 1, 2, 3, 4, 5].map(() => []);
    for (let m = 0; m < mipCount; m++) {
      const data = ktx.levels[m].levelData;
      const faceBytes = data.byteLength / 6;
      for (let f = 0; f < 6; f++) images[f].push(data.slice(f * faceBytes, (f + 1) * faceBytes));
    }
    info = { vkFormat: ktx.vkFormat, key };
  }
  const tex = uploadCube(key, size, mipCount, images);
  const levels = sampleEveryTexel(tex, size, mipCount, axes);
  loaded.set(id, { tex, size, mipCount });
  return { info, size, mipCount, levels };
};

// Run a fragment expression over the level-k grid with loaded cubes bound to `cube` and `cube2`.
// job: { textures: [file id, ...], prelude, expr, k, lod, s, gridSize, filter } or, instead of
// prelude and expr, `fragment`: a complete ES 3.00 fragment shader, with `vec4s`: {uniform name:
// flat values} to set.
window.runJob = function runJob(job, axes) {
  const cubes = job.textures.map((id) => {
    if (!loaded.has(id)) throw new Error(`job uses ${id}, which was not loaded`);
    return loaded.get(id);
  });
  let prog;
  if (job.fragment) {  // a complete fragment shader (e.g. cross-compiled from HLSL)
    if (!programs.has(job.fragment)) programs.set(job.fragment, program(job.fragment));
    prog = programs.get(job.fragment);
  } else {
    prog = gridProgram(job.prelude || '', job.expr);
  }
  // job.filter 'trilinear': LINEAR_MIPMAP_LINEAR for this job (as an engine binds the cubes)
  const setFilter = (min, mag) => cubes.forEach((c) => {
    gl.bindTexture(gl.TEXTURE_CUBE_MAP, c.tex);
    gl.texParameteri(gl.TEXTURE_CUBE_MAP, gl.TEXTURE_MIN_FILTER, min);
    gl.texParameteri(gl.TEXTURE_CUBE_MAP, gl.TEXTURE_MAG_FILTER, mag);
  });
  if (job.filter === 'trilinear') setFilter(gl.LINEAR_MIPMAP_LINEAR, gl.LINEAR);
  try {
    return renderGrid(prog, cubes.map((c) => c.tex), cubes[0].size, job.k || 0, { lod: job.lod, s: job.s }, axes,
                      job.gridSize, job.vec4s);
  } finally {
    if (job.filter === 'trilinear') setFilter(gl.NEAREST_MIPMAP_NEAREST, gl.NEAREST);
  }
};

window.cubebakeRenderer = (() => {
  const dbg = gl.getExtension('WEBGL_debug_renderer_info');
  return gl.getParameter(dbg ? dbg.UNMASKED_RENDERER_WEBGL : gl.RENDERER);
})();
window.cubebakeFloatLinear = floatLinear;
window.cubebakeBptc = !!bptc;
window.cubebakeReady = true;
