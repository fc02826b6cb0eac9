"""Imported first by tworotor_client.sweep: without the [sweep] extra (Dask, fmpy) the import
fails at once with a :class:`~tworotor_client._extras.MissingExtra` that names the extra."""
from ._extras import require

require("sweep", "tworotor_client.sweep")
