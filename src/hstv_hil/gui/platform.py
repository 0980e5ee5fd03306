"""Can Qt open a window here? Answered without starting Qt (whose own message on a missing
xcb library names the wrong one, then aborts the process): which platform Qt would take,
and for xcb, the system libraries its plugin cannot find, with the packages that give them.
Used by ``hstv-hil gui`` before Qt starts and by ``hstv-hil doctor``."""

from __future__ import annotations

import ctypes.util
import importlib.util
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

#: soname -> (Debian / Ubuntu package, Fedora package)
PACKAGES: dict[str, tuple[str, str]] = {
    "libxcb-cursor.so.0": ("libxcb-cursor0", "xcb-util-cursor"),
    "libxcb-icccm.so.4": ("libxcb-icccm4", "xcb-util-wm"),
    "libxcb-keysyms.so.1": ("libxcb-keysyms1", "xcb-util-keysyms"),
    "libxcb-image.so.0": ("libxcb-image0", "xcb-util-image"),
    "libxcb-render-util.so.0": ("libxcb-render-util0", "xcb-util-renderutil"),
    "libxcb-util.so.1": ("libxcb-util1", "xcb-util"),
    "libxcb-xkb.so.1": ("libxcb-xkb1", "libxcb"),
    "libxcb-shape.so.0": ("libxcb-shape0", "libxcb"),
    "libxcb-randr.so.0": ("libxcb-randr0", "libxcb"),
    "libxcb-xinerama.so.0": ("libxcb-xinerama0", "libxcb"),
    "libxcb-xinput.so.0": ("libxcb-xinput0", "libxcb"),
    "libxcb-sync.so.1": ("libxcb-sync1", "libxcb"),
    "libxcb-xfixes.so.0": ("libxcb-xfixes0", "libxcb"),
    "libxcb-shm.so.0": ("libxcb-shm0", "libxcb"),
    "libxcb-render.so.0": ("libxcb-render0", "libxcb"),
    "libxcb.so.1": ("libxcb1", "libxcb"),
    "libxkbcommon-x11.so.0": ("libxkbcommon-x11-0", "libxkbcommon-x11"),
    "libxkbcommon.so.0": ("libxkbcommon0", "libxkbcommon"),
    "libX11-xcb.so.1": ("libx11-xcb1", "libX11-xcb"),
    "libX11.so.6": ("libx11-6", "libX11"),
    "libSM.so.6": ("libsm6", "libSM"),
    "libICE.so.6": ("libice6", "libICE"),
    "libEGL.so.1": ("libegl1", "libglvnd-egl"),
    "libGL.so.1": ("libgl1", "libglvnd-glx"),
    "libOpenGL.so.0": ("libopengl0", "libglvnd-opengl"),
    "libfontconfig.so.1": ("libfontconfig1", "fontconfig"),
    "libfreetype.so.6": ("libfreetype6", "freetype"),
    "libdbus-1.so.3": ("libdbus-1-3", "dbus-libs"),
    "libglib-2.0.so.0": ("libglib2.0-0", "glib2"),
}
#: Qt 6.5+ loads this one at run time (not a link-time dependency ldd would list).
DLOPENED = ("libxcb-cursor.so.0",)
OFFSCREEN = (
    "QT_QPA_PLATFORM=offscreen draws without a screen (screenshots, tests) but shows no window"
)


@dataclass(frozen=True)
class QtPlatform:
    platform: str  # what Qt would use: xcb, wayland, offscreen, ... ("" when no Qt)
    can_open_window: bool
    detail: str
    missing: tuple[str, ...] = ()  # sonames the platform plugin cannot find
    fix: str = ""


def _plugin_dir() -> Path | None:
    spec = importlib.util.find_spec("PySide6")
    if spec is None or spec.origin is None:
        return None
    return Path(spec.origin).parent / "Qt" / "plugins" / "platforms"


def missing_libraries(plugin: Path) -> tuple[str, ...]:
    """The plugin's shared libraries the dynamic loader cannot find (``ldd``), and those Qt
    loads itself later (xcb-cursor)."""
    missing: list[str] = []
    ldd = shutil.which("ldd")
    if ldd is not None:
        out = subprocess.run([ldd, str(plugin)], capture_output=True, text=True, check=False)
        missing = re.findall(r"^\s*(\S+) => not found", out.stdout, flags=re.M)
    for soname in DLOPENED:
        stem = soname.removeprefix("lib").split(".so")[0]
        if ctypes.util.find_library(stem) is None:
            missing.append(soname)
    return tuple(dict.fromkeys(missing))


def install_line(missing: tuple[str, ...]) -> str:
    debian = sorted({PACKAGES.get(s, (s, s))[0] for s in missing})
    fedora = sorted({PACKAGES.get(s, (s, s))[1] for s in missing})
    return (
        f"Debian/Ubuntu: sudo apt install {' '.join(debian)}; "
        f"Fedora: sudo dnf install {' '.join(fedora)}"
    )


def chosen_platform() -> str:
    """The platform plugin Qt would load (QT_QPA_PLATFORM, else by the session)."""
    chosen = os.environ.get("QT_QPA_PLATFORM", "").split(":")[0].split(";")[0]
    if chosen:
        return chosen
    if sys.platform == "win32":
        return "windows"
    if sys.platform == "darwin":
        return "cocoa"
    return "wayland" if os.environ.get("WAYLAND_DISPLAY") else "xcb"


def qt_platform() -> QtPlatform:
    plugins = _plugin_dir()
    if plugins is None:
        return QtPlatform("", False, "PySide6 not installed", fix="pip install 'hstv-hil[gui]'")
    platform = chosen_platform()
    if platform in ("offscreen", "minimal"):
        return QtPlatform(
            platform,
            False,
            f"QT_QPA_PLATFORM={platform}: Qt draws without a screen and shows no window",
            fix="unset QT_QPA_PLATFORM on a desktop",
        )
    if platform in ("windows", "cocoa"):
        return QtPlatform(platform, True, "the system's own platform")
    if platform == "xcb" and not os.environ.get("DISPLAY"):
        return QtPlatform(
            "xcb", False, "no display (DISPLAY unset)", fix=f"run on a desktop; {OFFSCREEN}"
        )
    plugin = plugins / f"libq{platform}.so"
    if not plugin.exists():
        return QtPlatform(platform, False, f"no Qt platform plugin {plugin.name}")
    missing = missing_libraries(plugin) if platform == "xcb" else ()
    if missing:
        return QtPlatform(
            platform,
            False,
            f"the {platform} plugin cannot load: {', '.join(missing)} not found",
            missing,
            install_line(missing),
        )
    return QtPlatform(platform, True, f"{plugin.name} loadable")
