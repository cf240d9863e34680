"""The bundled wgpu viewer: reads what ``vegbake build`` exported and renders it.

``gltf`` reads the file, ``gpu`` holds the wind buffers and the compute animation pass,
``sky`` the Preetham daylight in numpy, ``render`` the offscreen renderer, ``app`` the window.
"""
