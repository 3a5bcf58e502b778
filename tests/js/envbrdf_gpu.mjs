// Sample a cubebake envbrdf table on a GPU: headless Chromium (playwright-core, Debian's browser),
// WebGL2 on SwiftShader. The table's texels (RG16F, row 0 first, as in the file) are uploaded with
// texImage2D as they are, and fragment shaders around the emitted include (GLSL, or HLSL through
// glslangValidator and spirv-cross) evaluate it at a grid of texture coordinates with LINEAR
// filtering and CLAMP_TO_EDGE, rendered into an RGBA32F framebuffer and read back.
//
// usage: node envbrdf_gpu.mjs JOB.json OUT.json
// JOB: { "grid": [columns, rows], "tables": [{"width", "height", "texels": base64 of the level's
//        bytes (W x H x 2 half floats), "shaders": [{"fragment": GLSL ES 3.00 source, "sampler":
//        the uniform name of its sampler2D}]}] }
// OUT: { "renderer", "rgba": [per table, per shader: float32 RGBA of every grid pixel, row 0 first] }
import fs from 'node:fs';
import { runOnPage } from './browser.mjs';

const [jobPath, outPath] = process.argv.slice(2);
const job = JSON.parse(fs.readFileSync(jobPath, 'utf8'));

await runOnPage(async (page) => {
  await page.setContent('<canvas id="c" width="1" height="1"></canvas>');
  const out = await page.evaluate((job) => {
    const gl = document.getElementById('c').getContext('webgl2', { antialias: false });
    if (!gl) throw new Error('no WebGL2 context');
    if (!gl.getExtension('EXT_color_buffer_float')) throw new Error('no EXT_color_buffer_float');
    const [cols, rows] = job.grid;
    const compile = (type, src) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s) + '\n' + src);
      return s;
    };
    const target = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, target);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGBA32F, cols, rows);
    const fb = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, target, 0);
    gl.viewport(0, 0, cols, rows);
    const results = [];
    for (const table of job.tables) {
    const bytes = Uint8Array.from(atob(table.texels), (c) => c.charCodeAt(0));
    const tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, tex);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RG16F, table.width, table.height, 0, gl.RG, gl.HALF_FLOAT,
                  new Uint16Array(bytes.buffer));
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    const perShader = [];
    for (const shader of table.shaders) {
      const prog = gl.createProgram();
      gl.attachShader(prog, compile(gl.VERTEX_SHADER, `#version 300 es
        void main() {
          vec2 corner = vec2(float((gl_VertexID & 1) << 2), float((gl_VertexID & 2) << 1)) - 1.0;
          gl_Position = vec4(corner, 0.0, 1.0);
        }`));
      gl.attachShader(prog, compile(gl.FRAGMENT_SHADER, shader.fragment));
      gl.linkProgram(prog);
      if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(prog));
      gl.useProgram(prog);
      gl.activeTexture(gl.TEXTURE0);
      gl.bindTexture(gl.TEXTURE_2D, tex);
      gl.uniform1i(gl.getUniformLocation(prog, shader.sampler), 0);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
      const rgba = new Float32Array(cols * rows * 4);
      gl.readPixels(0, 0, cols, rows, gl.RGBA, gl.FLOAT, rgba);  // row 0 = gl_FragCoord.y 0.5 first
      perShader.push(Array.from(rgba));
    }
    results.push(perShader);
    }
    return { renderer: gl.getParameter(gl.RENDERER), rgba: results };
  }, job);
  fs.writeFileSync(outPath, JSON.stringify(out));
});
