"""Movies and stills of a motion on its model, drawn by MuJoCo's offscreen renderer.

:func:`tsmc.render.scene.render_motion` plans the frames of a coordinates file (the model's
poses at the frame times, the experimental markers, the camera that follows the root body)
and :func:`tsmc.render.video.write_render` draws and encodes them as ``.mp4``, ``.gif`` or,
for one frame, ``.png``. :mod:`tsmc.render.backend` chooses a headless OpenGL backend.
"""
