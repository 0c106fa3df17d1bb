"""Pictures: the figures' look (`style`), the figures drawn from the tables beside them (`figures`),
``uavsim plot`` (`redraw`) and ``uavsim animate`` (`animate`)."""
