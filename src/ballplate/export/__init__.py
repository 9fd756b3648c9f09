"""From the Python controller to code for a board: the C99 export (``export.ccode``), the
software-in-the-loop check of the exported code (``export.sil``) and the hardware-in-the-loop bridge
with its frame protocol (``export.hil``)."""
