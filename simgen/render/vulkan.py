"""Which Vulkan driver Filament draws with: the first device's name and driver info.

Asked of the Vulkan loader directly (``vkGetPhysicalDeviceProperties2`` with
``VkPhysicalDeviceDriverProperties``, core since Vulkan 1.2), through :mod:`ctypes`, so no
``vulkaninfo`` is needed. On a machine without a GPU the answer is Mesa's lavapipe, e.g.
``llvmpipe (LLVM 15.0.6, 256 bits); Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)``. Its Mesa version
decides how much memory a Filament process keeps (:mod:`simgen.render.filament`), and the
string goes into every shard (attribute ``render_driver``, docs/schema.md).

Call it in a subprocess where a failing Vulkan must not take the caller down
(:func:`simgen.render.backend.render_driver` does).
"""

from __future__ import annotations

import ctypes
import re

_APPLICATION_INFO = 0
_INSTANCE_CREATE_INFO = 1
_PHYSICAL_DEVICE_PROPERTIES_2 = 1000059001
_PHYSICAL_DEVICE_DRIVER_PROPERTIES = 1000196000
_API_1_2 = (1 << 22) | (2 << 12)


class _ApplicationInfo(ctypes.Structure):
    _fields_ = [("sType", ctypes.c_int), ("pNext", ctypes.c_void_p),
                ("pApplicationName", ctypes.c_char_p), ("applicationVersion", ctypes.c_uint32),
                ("pEngineName", ctypes.c_char_p), ("engineVersion", ctypes.c_uint32),
                ("apiVersion", ctypes.c_uint32)]


class _InstanceCreateInfo(ctypes.Structure):
    _fields_ = [("sType", ctypes.c_int), ("pNext", ctypes.c_void_p), ("flags", ctypes.c_uint32),
                ("pApplicationInfo", ctypes.POINTER(_ApplicationInfo)),
                ("enabledLayerCount", ctypes.c_uint32), ("ppEnabledLayerNames", ctypes.c_void_p),
                ("enabledExtensionCount", ctypes.c_uint32),
                ("ppEnabledExtensionNames", ctypes.c_void_p)]


class _DriverProperties(ctypes.Structure):
    _fields_ = [("sType", ctypes.c_int), ("pNext", ctypes.c_void_p),
                ("driverID", ctypes.c_uint32), ("driverName", ctypes.c_char * 256),
                ("driverInfo", ctypes.c_char * 256), ("conformanceVersion", ctypes.c_uint8 * 4)]


class _Properties2(ctypes.Structure):
    # VkPhysicalDeviceProperties up to deviceName; the rest (UUID, limits, sparse properties:
    # 568 bytes) lands in a spare buffer.
    _fields_ = [("sType", ctypes.c_int), ("pNext", ctypes.c_void_p),
                ("apiVersion", ctypes.c_uint32), ("driverVersion", ctypes.c_uint32),
                ("vendorID", ctypes.c_uint32), ("deviceID", ctypes.c_uint32),
                ("deviceType", ctypes.c_int), ("deviceName", ctypes.c_char * 256),
                ("rest", ctypes.c_uint8 * 4096)]


def vulkan_driver() -> str:
    """``"<device name>; <driver info>"`` of the first Vulkan device.

    Raises:
        OSError: no Vulkan loader (``libvulkan.so.1``), no instance or no device.
    """
    vk = ctypes.CDLL("libvulkan.so.1")
    app = _ApplicationInfo(_APPLICATION_INFO, None, b"simgen", 0, None, 0, _API_1_2)
    info = _InstanceCreateInfo(_INSTANCE_CREATE_INFO, None, 0, ctypes.pointer(app), 0, None,
                               0, None)
    instance = ctypes.c_void_p()
    if (code := vk.vkCreateInstance(ctypes.byref(info), None, ctypes.byref(instance))) != 0:
        raise OSError(f"vkCreateInstance failed (VkResult {code})")
    try:
        count = ctypes.c_uint32(1)
        devices = (ctypes.c_void_p * 1)()
        code = vk.vkEnumeratePhysicalDevices(instance, ctypes.byref(count), devices)
        if code not in (0, 5) or count.value == 0:  # 5: VK_INCOMPLETE (more than one)
            raise OSError(f"no Vulkan device (VkResult {code})")
        driver = _DriverProperties(_PHYSICAL_DEVICE_DRIVER_PROPERTIES, None)
        props = _Properties2(_PHYSICAL_DEVICE_PROPERTIES_2,
                             ctypes.cast(ctypes.pointer(driver), ctypes.c_void_p))
        vk.vkGetPhysicalDeviceProperties2(ctypes.c_void_p(devices[0]), ctypes.byref(props))
    finally:
        vk.vkDestroyInstance(instance, None)
    name = props.deviceName.decode(errors="replace")
    detail = driver.driverInfo.decode(errors="replace") or driver.driverName.decode(
        errors="replace")
    return f"{name}; {detail}" if detail else name


def mesa_version(driver: str) -> tuple[int, int] | None:
    """(major, minor) of the Mesa named in a :func:`vulkan_driver` string, None if none is."""
    m = re.search(r"\bMesa (\d+)\.(\d+)", driver)
    return (int(m.group(1)), int(m.group(2))) if m else None


#: Frames a process renders with Filament before a fresh process replaces it (at a shard
#: boundary, at least one shard), where its driver keeps what it inlines: lavapipe before
#: Mesa 25, ~7.5 MB a frame of five cameras (:mod:`simgen.render.filament`, Memory), or a
#: lavapipe whose version cannot be read. With 20, no process renders more than a 2-shard
#: render of 10-frame shards does, so 10 such shards peak within 150 MB of 2
#: (``bench/soak.py`` at 96 x 128 on Mesa 22.3: +100 MB; +137 MB with 30, +198 MB with 40,
#: +429 MB with 100); a replacement costs a model build (about 6 s) per 20 frames.
FRAMES_PER_PROCESS = 20
#: The first Mesa whose lavapipe was measured to keep nothing per frame: 25.0.7 (Debian 12
#: backports), 0.7 MB a frame over the first 30 frames, then flat (843 -> 863 MB over 80
#: frames at 96 x 128). Mesa 23 and 24 cache inlined shaders too by their source, but were
#: not measured here, so they keep the bound.
MESA_WITHOUT_LEAK = (25, 0)


def driver_frames_per_process(driver: str) -> int | None:
    """Frames a Filament process renders on ``driver`` (a
    :func:`~simgen.render.backend.render_driver` string) before it is replaced; None: no bound.

    :data:`FRAMES_PER_PROCESS` on a lavapipe older than :data:`MESA_WITHOUT_LEAK` or of
    unknown version (``unknown``: the probe failed); None on a newer lavapipe or a GPU's driver
    (which compiles no shader per frame; not measured here).
    """
    if "llvmpipe" not in driver and driver != "unknown":
        return None
    version = mesa_version(driver)
    return None if version is not None and version >= MESA_WITHOUT_LEAK else FRAMES_PER_PROCESS


if __name__ == "__main__":
    print(vulkan_driver())
