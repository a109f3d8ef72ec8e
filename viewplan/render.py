"""Triangle-ID rendering: the only module that touches OpenGL.

One pyrender ``OffscreenRenderer`` provides the context (OSMesa by default, EGL with
``PYOPENGL_PLATFORM=egl``); the mesh is uploaded once and drawn for every view into a
single-sample RGBA8 framebuffer with a 32-bit float depth buffer. The fragment shader
writes ``gl_PrimitiveID + 1`` as a 24-bit colour, so every face has its own exact ID
without un-sharing vertices, and nothing is blended: no lighting, no multisampling, no
dithering, no blending. Both sides are drawn (meshes with inverted or inconsistent winding
still give correct visibility), except where the faces turned away cannot be nearest: a closed,
consistently wound surface seen from outside (:mod:`viewplan.solid`).
"""

from __future__ import annotations

import ctypes
import os

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import numpy as np  # noqa: E402

from .cameras import Cameras  # noqa: E402
from .errors import RenderError  # noqa: E402
from .mesh import Mesh  # noqa: E402

_VERTEX = """#version 330 core
layout(location = 0) in vec3 position;
uniform mat4 mvp;
void main() { gl_Position = mvp * vec4(position, 1.0); }
"""

_FRAGMENT = """#version 330 core
out vec4 color;
void main() {
    uint id = uint(gl_PrimitiveID) + 1u;
    color = vec4(float(id & 255u), float((id >> 8) & 255u), float((id >> 16) & 255u), 255.0) / 255.0;
}
"""


def pixel_counts(raw_ids: np.ndarray, n_faces: int) -> np.ndarray:
    """(F,) int64 pixels per face of a :meth:`IdRenderer.raw_ids` image."""
    return np.bincount(raw_ids.ravel(), minlength=n_faces + 1)[1:]


#: True once this process has made a GL context: its driver may keep threads that a fork would not copy.
CONTEXT_MADE = False


class IdRenderer:
    """Render face-ID images of one mesh from many cameras, reusing one context and upload.

    Parameters
    ----------
    mesh : Mesh
    width, height : int
        Image size shared by all cameras rendered with this instance.
    """

    def __init__(self, mesh: Mesh, width: int, height: int):
        try:
            import pyrender
            from OpenGL import GL
        except Exception as exc:  # missing libOSMesa/libEGL surfaces as ImportError or OSError
            raise RenderError(
                f"OpenGL back end {os.environ['PYOPENGL_PLATFORM']!r} unavailable ({exc}); "
                "install libosmesa6 (Debian) or set PYOPENGL_PLATFORM=egl"
            ) from None
        # The raw entry point writes straight into our buffer; PyOpenGL's wrapper would allocate.
        from OpenGL.raw.GL.VERSION.GL_1_0 import glReadPixels

        self._gl, self._read_pixels = GL, glReadPixels
        self.mesh, self.width, self.height = mesh, width, height
        global CONTEXT_MADE
        CONTEXT_MADE = True
        try:
            self._offscreen = pyrender.OffscreenRenderer(width, height)
        except Exception as exc:
            raise RenderError(f"cannot create an off-screen GL context: {exc}") from None
        self._program = self._link()
        self._mvp = GL.glGetUniformLocation(self._program, "mvp")
        self._fbo = self._framebuffer()
        self._center, _ = mesh.bounding_sphere
        self._vao, self._count = self._upload(mesh)
        self._pixels = np.empty((height, width), dtype=np.uint32)

    def _link(self):
        GL = self._gl
        from OpenGL.GL import shaders

        return shaders.compileProgram(
            shaders.compileShader(_VERTEX, GL.GL_VERTEX_SHADER),
            shaders.compileShader(_FRAGMENT, GL.GL_FRAGMENT_SHADER),
            validate=False,
        )

    def _framebuffer(self):
        GL = self._gl
        color, depth = GL.glGenRenderbuffers(2)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, color)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA8, self.width, self.height)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, depth)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT32F, self.width, self.height)
        fbo = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fbo)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, color)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, depth)
        if GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RenderError("the ID framebuffer is incomplete")
        return fbo

    def _upload(self, mesh: Mesh):
        GL = self._gl
        # Centred float32 positions keep depth and rasterisation precise far from the origin.
        vertices = np.ascontiguousarray(mesh.vertices - self._center, dtype=np.float32)
        indices = np.ascontiguousarray(mesh.faces, dtype=np.uint32)
        vao = GL.glGenVertexArrays(1)
        GL.glBindVertexArray(vao)
        vbo, ebo = GL.glGenBuffers(2)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, vertices.nbytes, vertices, GL.GL_STATIC_DRAW)
        GL.glEnableVertexAttribArray(0)
        GL.glVertexAttribPointer(0, 3, GL.GL_FLOAT, GL.GL_FALSE, 0, None)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, ebo)
        GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, indices.nbytes, indices, GL.GL_STATIC_DRAW)
        return vao, indices.size

    def render_ids(self, cameras: Cameras, i: int) -> np.ndarray:
        """Face-ID image of camera ``i``.

        Returns
        -------
        (H, W) int64
            Face index per pixel, -1 for background; row 0 is the top of the image.
        """
        raw = self._draw(cameras, i)
        return (raw[::-1].astype(np.int64) & 0xFFFFFF) - 1

    def face_pixels(self, cameras: Cameras, i: int) -> np.ndarray:
        """(F,) int64 number of pixels in which each face is the nearest surface."""
        return pixel_counts(self.raw_ids(cameras, i), self.mesh.n_faces)

    def raw_ids(self, cameras: Cameras, i: int, facing: int = 0) -> np.ndarray:
        """(H, W) uint32 face index + 1 per pixel (0: background); row 0 is the *bottom* (GL order).

        ``facing`` (:func:`viewplan.solid.facing`): +1 draws only the faces turned towards the
        camera, -1 only those turned away, 0 both; the first two are for cameras from which the
        others cannot be nearest, and give the same image faster.
        The array is the renderer's own buffer, overwritten by the next call.
        """
        raw = self._draw(cameras, i, facing)
        raw &= 0xFFFFFF
        return raw

    def _draw(self, cameras: Cameras, i: int, facing: int = 0) -> np.ndarray:
        GL = self._gl
        if (cameras.width, cameras.height) != (self.width, self.height):
            raise RenderError(f"renderer is {self.width}x{self.height}, cameras are {cameras.width}x{cameras.height}")
        view = cameras.view_matrix(i)
        view[:3, 3] += view[:3, :3] @ self._center  # the mesh was uploaded centred
        mvp = (cameras.projection_matrix(i) @ view).astype(np.float32)
        self._offscreen._platform.make_current()  # another renderer may have taken the thread's context
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._fbo)
        GL.glViewport(0, 0, self.width, self.height)
        for cap in (GL.GL_BLEND, GL.GL_DITHER, GL.GL_MULTISAMPLE):
            GL.glDisable(cap)
        if facing:
            GL.glEnable(GL.GL_CULL_FACE)
            GL.glCullFace(GL.GL_BACK if facing > 0 else GL.GL_FRONT)  # counter-clockwise faces are front
        else:
            GL.glDisable(GL.GL_CULL_FACE)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_LESS)
        GL.glClearColor(0.0, 0.0, 0.0, 0.0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glUseProgram(self._program)
        GL.glUniformMatrix4fv(self._mvp, 1, GL.GL_TRUE, mvp)
        GL.glBindVertexArray(self._vao)
        GL.glDrawElements(GL.GL_TRIANGLES, self._count, GL.GL_UNSIGNED_INT, None)
        self._read_pixels(0, 0, self.width, self.height, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE,
                         self._pixels.ctypes.data_as(ctypes.c_void_p))
        return self._pixels

    def close(self) -> None:
        """Release the GL context."""
        if self._offscreen is not None:
            self._offscreen.delete()
            self._offscreen = None

    def __enter__(self) -> IdRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
