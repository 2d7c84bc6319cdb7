"""Rerun views of live topics and bags (``rerun_view``).

- `entities`: the entity catalogue; `blueprint`: the needle-insertion blueprint.
- `views`: the logger (over `columns`: timelines, column batches, events); `style`: colours and
  series styles; `plots`: the x-y plot frames; `robot`: the 5-DOF robot drawing; `tissue`: the
  tissue slab; `analytics`: Rerun's usage analytics off.
- `decode`: messages to columns; `bag_source`: a bag into the logger; `live`: topics into it.
"""
