// A small DDS reader for the subset cubebake writes: DX10 header (DXGI formats) and the legacy
// uncompressed header (8-bit channels found by bit masks), cube maps with full or partial chains.
// Written from Microsoft's "DDS file layout" and "DDS_HEADER / DDS_PIXELFORMAT /
// DDS_HEADER_DXT10" reference pages; not derived from cubebake's writer.
//
// parseDDS(ArrayBuffer) -> { header, dx10, format, width, height, mipCount, faces,
//                            images[face][level] = Uint8Array (tightly packed rows) }

export const DXGI = {
  R32G32B32A32_FLOAT: 2, R16G16B16A16_FLOAT: 10, R10G10B10A2_UNORM: 24,
  R8G8B8A8_UNORM: 28, R8G8B8A8_UNORM_SRGB: 29, R8_UNORM: 61, R9G9B9E5_SHAREDEXP: 67,
  R11G11B10_FLOAT: 26, BC6H_UF16: 95,
};
const DXGI_BYTES = { 2: 16, 10: 8, 24: 4, 26: 4, 28: 4, 29: 4, 61: 1, 67: 4, 95: 16 };
// Block-compressed formats: 4 x 4 texel blocks of DXGI_BYTES bytes, ceil(w / 4) x ceil(h / 4) of them.
const DXGI_BLOCK = { 95: 4 };
const DDPF_ALPHAPIXELS = 0x1, DDPF_FOURCC = 0x4, DDPF_RGB = 0x40, DDPF_LUMINANCE = 0x20000;
const DDSCAPS2_CUBEMAP = 0x200, DDSCAPS2_ALLFACES = 0xfc00;

function fourCC(v) {
  return String.fromCharCode(v & 255, (v >>> 8) & 255, (v >>> 16) & 255, (v >>> 24) & 255);
}

export function parseDDS(buffer) {
  const view = new DataView(buffer);
  if (view.getUint32(0, true) !== 0x20534444) throw new Error('not a DDS file (magic)');
  const u32 = (o) => view.getUint32(o, true);
  const header = {
    size: u32(4), flags: u32(8), height: u32(12), width: u32(16), pitchOrLinearSize: u32(20),
    depth: u32(24), mipMapCount: u32(28),
    pf: { size: u32(76), flags: u32(80), fourCC: fourCC(u32(84)), rgbBitCount: u32(88),
          rMask: u32(92), gMask: u32(96), bMask: u32(100), aMask: u32(104) },
    caps: u32(108), caps2: u32(112), caps3: u32(116), caps4: u32(120),
  };
  if (header.size !== 124 || header.pf.size !== 32) throw new Error('bad DDS header sizes');
  let offset = 128;
  let dx10 = null;
  let format;
  if ((header.pf.flags & DDPF_FOURCC) && header.pf.fourCC === 'DX10') {
    dx10 = { dxgiFormat: u32(128), resourceDimension: u32(132), miscFlag: u32(136),
             arraySize: u32(140), miscFlags2: u32(144) };
    offset = 148;
    if (!(dx10.dxgiFormat in DXGI_BYTES)) throw new Error(`unsupported DXGI format ${dx10.dxgiFormat}`);
    format = { dxgi: dx10.dxgiFormat, bytes: DXGI_BYTES[dx10.dxgiFormat], block: DXGI_BLOCK[dx10.dxgiFormat] || 1 };
  } else if (header.pf.flags & (DDPF_RGB | DDPF_LUMINANCE)) {
    const bits = header.pf.rgbBitCount;
    if (bits % 8) throw new Error(`unsupported legacy bit count ${bits}`);
    const masks = [header.pf.rMask, header.pf.gMask, header.pf.bMask,
                   (header.pf.flags & DDPF_ALPHAPIXELS) ? header.pf.aMask : 0];
    // byte index of each 8-bit channel, -1 when absent
    const shifts = masks.map((m) => {
      if (!m) return -1;
      for (let b = 0; b < bits / 8; b++) if ((m >>> 0) === ((0xff << (8 * b)) >>> 0)) return b;
      throw new Error(`unsupported legacy channel mask 0x${(m >>> 0).toString(16)}`);
    });
    if (header.pf.flags & DDPF_LUMINANCE) { shifts[1] = shifts[0]; shifts[2] = shifts[0]; }
    format = { legacy: true, bytes: bits / 8, shifts, luminance: !!(header.pf.flags & DDPF_LUMINANCE) };
  } else {
    throw new Error(`unsupported DDS pixel format flags 0x${header.pf.flags.toString(16)}`);
  }
  const isCube = dx10 ? (dx10.miscFlag & 0x4) !== 0 : (header.caps2 & DDSCAPS2_CUBEMAP) !== 0;
  const faces = isCube ? 6 * (dx10 ? dx10.arraySize : 1) : 1;
  if (!dx10 && isCube && (header.caps2 & DDSCAPS2_ALLFACES) !== DDSCAPS2_ALLFACES) {
    throw new Error('legacy cube map without all six faces');
  }
  const mipCount = Math.max(1, header.mipMapCount);
  const images = [];
  // Layout: for each face (array slice) every level from the largest down, rows tightly packed.
  for (let f = 0; f < faces; f++) {
    const levels = [];
    for (let m = 0; m < mipCount; m++) {
      const w = Math.max(1, header.width >> m), h = Math.max(1, header.height >> m);
      const b = format.block || 1;
      const n = Math.ceil(w / b) * Math.ceil(h / b) * format.bytes;
      if (offset + n > buffer.byteLength) throw new Error('DDS file is truncated');
      levels.push(new Uint8Array(buffer.slice(offset, offset + n)));
      offset += n;
    }
    images.push(levels);
  }
  return { header, dx10, format, width: header.width, height: header.height, mipCount, faces,
           images, trailingBytes: buffer.byteLength - offset };
}
