"""tools/torch_download_sizes.py: the grouping and sums of a pip report (offline: a fake report)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

TOOL = Path(__file__).resolve().parents[2] / "tools" / "torch_download_sizes.py"


def _tool():
    spec = importlib.util.spec_from_file_location("torch_download_sizes", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_wheels_are_grouped_and_summed(tmp_path):
    tool = _tool()
    local = tmp_path / "sympy-1.14.0-py3-none-any.whl"
    local.write_bytes(b"x" * 7)
    report = {"install": [
        {"metadata": {"name": "torch", "version": "2.13.0"}, "download_info": {"url": "https://h/torch-2.13.0.whl"}},
        {"metadata": {"name": "nvidia-cublas", "version": "13"}, "download_info": {"url": "https://h/nvidia_cublas.whl"}},
        {"metadata": {"name": "triton", "version": "3"}, "download_info": {"url": "https://h/triton.whl"}},
        {"metadata": {"name": "sympy", "version": "1.14.0"}, "download_info": {"url": local.as_uri()}},
    ]}
    remote = {"torch-2.13.0.whl": 100, "nvidia_cublas.whl": 20, "triton.whl": 3}
    sizes = tool.sizes_from_report(report, lambda url: remote.get(url.rsplit("/", 1)[-1]) or tool.url_size(url))
    assert sizes["groups"] == {"torch": 100, "cuda": 23, "other": 7} and sizes["total"] == 130
    assert [w["group"] for w in sizes["wheels"]] == ["torch", "cuda", "cuda", "other"]
