"""seasnake: guidance and inspection mission planner for underwater snake robots."""

__version__ = "0.1.0"

from seasnake import jit_cache as _jit_cache

# before any module applies @njit(cache=True): compiled code keyed by its source (see jit_cache)
JIT_CACHE_DIR = _jit_cache.configure()
