"""Anisotropic texture filtering for MuJoCo's offscreen renders.

MuJoCo stretches each square cube-texture cell over its box face and samples it with
trilinear mipmapping, which picks the mip level from the *larger* of the two screen-space
footprints. On a face much longer than wide (a book's 2.8 x 24.5 cm spine seen head-on)
the narrow direction decides, so the long direction is sampled from a level several
times too coarse and the print is smeared along it: an artefact of the renderer (a real
camera sees the print sharp), and the main reason thin faces gave SIFT few matches.
Anisotropic filtering (``GL_EXT_texture_filter_anisotropic``; Mesa's llvmpipe has it)
samples along the long footprint instead. MuJoCo has no option for it, so it is set on
the textures MuJoCo uploaded, before each frame (cheap: one call per texture).
"""

from __future__ import annotations

import mujoco

_TEXTURE_MAX_ANISOTROPY = 0x84FE  # GL_TEXTURE_MAX_ANISOTROPY_EXT
_MAX_TEXTURE_MAX_ANISOTROPY = 0x84FF  # GL_MAX_TEXTURE_MAX_ANISOTROPY_EXT
MAX_ANISOTROPY = 16.0  # samples along the long footprint (the GL cap is usually 16)


def enable_anisotropic_filtering(model: mujoco.MjModel, context: mujoco.MjrContext) -> int:
    """Sets anisotropic filtering on every texture ``context`` holds for ``model``.

    Call with the context's GL context current. Does nothing where the GL lacks the
    extension.

    Args:
        model: The model whose textures the context uploaded.
        context: MuJoCo's render context.

    Returns:
        How many textures were changed (0 without the extension).
    """
    from OpenGL import GL

    try:
        limit = float(GL.glGetFloatv(_MAX_TEXTURE_MAX_ANISOTROPY))
    except GL.GLError:
        return 0
    if not limit > 1.0:
        return 0
    amount = min(MAX_ANISOTROPY, limit)
    changed = 0
    for index in range(min(model.ntex, context.ntexture)):
        # NB: MuJoCo uploads 2D textures as GL_TEXTURE_2D, cube and skybox textures as
        # GL_TEXTURE_CUBE_MAP; the context records which (as an mjtTexture).
        is_2d = int(context.textureType[index]) == mujoco.mjtTexture.mjTEXTURE_2D
        target = GL.GL_TEXTURE_2D if is_2d else GL.GL_TEXTURE_CUBE_MAP
        GL.glBindTexture(target, int(context.texture[index]))
        GL.glTexParameterf(target, _TEXTURE_MAX_ANISOTROPY, amount)
        GL.glBindTexture(target, 0)
        changed += 1
    return changed
