"""The usdface USD schema plugin (codeless: plugInfo.json + generatedSchema.usda).

This folder is the plugin: point ``PXR_PLUGINPATH_NAME`` at it for tools that
do not import usdface (usdview, usdcat), or let ``import usdface`` register it.
"""
