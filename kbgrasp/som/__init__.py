"""The dynamic self-organizing network of Yang & Jeon: BLSOM, initializations, growth, codebook.

Public names (see docs/paper-notes.md for the paper's ambiguities and our choices):

- :func:`init_gaussian_kernel`, :func:`init_kaufman`: initial neurons as row indices.
- :class:`BLSOM`: batch-learning SOM with the input-space neighbourhood (eqs 1-4).
- :class:`GrowingSOM`: BLSOM with the auto-growing dynamics of Table II.
- :class:`DensityGrowing`: the density-based baseline (our reconstruction of ref. [22]).
- :class:`LayeredNetwork` and :class:`Codebook`: the four-layer network, eq-13 selection, update.
- :class:`PsiLayout`: where T, D, O, G sit in a row, and the task bits of each task name;
  the application gives one to the network and to every codebook it loads. This package
  imports nothing of kbgrasp outside ``kbgrasp.som``.
"""

from kbgrasp.som.blsom import BLSOM
from kbgrasp.som.codebook import SCHEMA, Codebook
from kbgrasp.som.density import DensityGrowing
from kbgrasp.som.growing import GrowingSOM, GrowthCapWarning, initial_count
from kbgrasp.som.init import gaussian_kernel, init_gaussian_kernel, init_kaufman
from kbgrasp.som.layout import PsiLayout
from kbgrasp.som.metrics import adjusted_rand_index, quantization_error, regions_captured
from kbgrasp.som.network import LayeredNetwork

__all__ = [
    "BLSOM",
    "SCHEMA",
    "Codebook",
    "DensityGrowing",
    "GrowingSOM",
    "GrowthCapWarning",
    "LayeredNetwork",
    "PsiLayout",
    "adjusted_rand_index",
    "gaussian_kernel",
    "init_gaussian_kernel",
    "init_kaufman",
    "initial_count",
    "quantization_error",
    "regions_captured",
]
