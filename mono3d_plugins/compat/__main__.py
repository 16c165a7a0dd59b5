"""``python -m mono3d_plugins.compat``: print which compatibility fixes are in effect."""
import mono3d_plugins.compat

print(mono3d_plugins.compat.format_status())
