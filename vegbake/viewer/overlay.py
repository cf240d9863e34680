"""A text label drawn over the frame (top left): which level of detail is showing.

The text is rasterised by Pillow's built-in bitmap font into a small RGBA texture and
drawn as one alpha-blended quad in its own render pass after the frame, so it works on
any output view the viewer renders into.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Label", "label_image"]

_WGSL = """
struct U { rect: vec4<f32> };
@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var tex: texture_2d<f32>;
@group(0) @binding(2) var samp: sampler;
struct VO { @builtin(position) p: vec4<f32>, @location(0) uv: vec2<f32> };
@vertex fn vs(@builtin(vertex_index) i: u32) -> VO {
  var c = array<vec2<f32>, 6>(vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(0.0, 1.0),
                              vec2(0.0, 1.0), vec2(1.0, 0.0), vec2(1.0, 1.0));
  let k = c[i];
  var o: VO;
  o.p = vec4(mix(u.rect.x, u.rect.z, k.x), mix(u.rect.y, u.rect.w, k.y), 0.0, 1.0);
  o.uv = k;
  return o;
}
@fragment fn fs(i: VO) -> @location(0) vec4<f32> { return textureSample(tex, samp, i.uv); }
"""


def label_image(text: str, scale: int = 2) -> np.ndarray:
    """White text on a translucent dark box, (h, w, 4) uint8 (straight alpha)."""
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default()
    probe = ImageDraw.Draw(Image.new("L", (1, 1)))
    x0, y0, x1, y1 = probe.textbbox((0, 0), text, font=font)
    w, h = x1 - x0 + 8, y1 - y0 + 6
    img = Image.new("RGBA", (w, h), (0, 0, 0, 160))
    ImageDraw.Draw(img).text((4 - x0, 3 - y0), text, fill=(255, 255, 255, 255), font=font)
    arr = np.asarray(img)
    return np.repeat(np.repeat(arr, scale, axis=0), scale, axis=1)


class Label:
    """A label pipeline for one output format; :meth:`encode` draws it into a view."""

    def __init__(self, device, output_format: str):
        import wgpu

        self.wgpu = wgpu
        self.device = device
        module = device.create_shader_module(code=_WGSL)
        blend = {"color": {"src_factor": "src-alpha", "dst_factor": "one-minus-src-alpha",
                           "operation": "add"},
                 "alpha": {"src_factor": "one", "dst_factor": "one-minus-src-alpha",
                           "operation": "add"}}
        self.pipeline = device.create_render_pipeline(
            layout="auto", vertex={"module": module, "entry_point": "vs"},
            fragment={"module": module, "entry_point": "fs",
                      "targets": [{"format": output_format, "blend": blend}]},
            primitive={"topology": "triangle-list"})
        self.uniform = device.create_buffer(size=16, usage=wgpu.BufferUsage.UNIFORM
                                            | wgpu.BufferUsage.COPY_DST)
        self.sampler = device.create_sampler(mag_filter="nearest", min_filter="nearest")
        self.text = None
        self.size = (0, 0)
        self.bind = None

    def set_text(self, text: str):
        if text == self.text:
            return
        wgpu = self.wgpu
        img = np.ascontiguousarray(label_image(text))
        h, w = img.shape[:2]
        tex = self.device.create_texture(size=(w, h, 1), format="rgba8unorm",
                                         usage=wgpu.TextureUsage.TEXTURE_BINDING
                                         | wgpu.TextureUsage.COPY_DST)
        self.device.queue.write_texture({"texture": tex}, img.tobytes(),
                                        {"bytes_per_row": w * 4, "rows_per_image": h}, (w, h, 1))
        self.bind = self.device.create_bind_group(
            layout=self.pipeline.get_bind_group_layout(0),
            entries=[{"binding": 0, "resource": {"buffer": self.uniform}},
                     {"binding": 1, "resource": tex.create_view()},
                     {"binding": 2, "resource": self.sampler}])
        self.text, self.size = text, (w, h)

    def encode(self, enc, view, frame_size):
        """Draw the label at the top left of a ``frame_size`` (w, h) view."""
        if self.bind is None:
            return
        fw, fh = frame_size
        w, h = self.size
        x0, y0 = 8, 8
        rect = np.float32([2 * x0 / fw - 1, 1 - 2 * y0 / fh, 2 * (x0 + w) / fw - 1,
                           1 - 2 * (y0 + h) / fh])
        self.device.queue.write_buffer(self.uniform, 0, rect.tobytes())
        rp = enc.begin_render_pass(color_attachments=[{"view": view, "load_op": "load",
                                                       "store_op": "store"}])
        rp.set_pipeline(self.pipeline)
        rp.set_bind_group(0, self.bind)
        rp.draw(6)
        rp.end()
