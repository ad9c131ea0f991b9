"""Push-T's picture as the benchmark draws it (stable-worldmodel / DINO-WM).

The benchmark draws its pymunk space with pymunk's own debug-draw traversal on
a 512 px pygame surface and resizes that to 224 px with OpenCV's bilinear
filter; its data pipeline then resizes the 224 px frame to the model's size
with PIL's bilinear filter. Drawing through the same traversal keeps every
detail of that picture: the draw order, shapes filled in a colour 1.2x lighter
than their outline, 4 px outlines with round caps, the agent's lighter inner
disc, and the thin contact-point lines pymunk emits while bodies touch.
"""

from __future__ import annotations

import os

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pygame  # noqa: E402
import pymunk  # noqa: E402

WINDOW = 512  # the benchmark's surface
CANVAS = 224  # its rendered frame
BACKGROUND = (255, 255, 255)
GOAL_COLOR = (144, 238, 144, 255)  # LightGreen
BLOCK_COLOR = (119, 136, 153, 255)  # LightSlateGray
AGENT_COLOR = (65, 105, 225, 255)  # RoyalBlue
WALL_COLOR = (211, 211, 211, 255)  # LightGray
OUTLINE = 2  # every polygon's outline radius


def _px(p) -> tuple[int, int]:
    return round(p[0]), round(p[1])


def _lighter(color) -> tuple[int, int, int, int]:
    """1.2 x the colour in float32, capped at 255, rounded (pymunk's as_int)."""
    c = np.minimum(1.2 * np.float32([color.r, color.g, color.b, color.a]), np.float32(255))
    return tuple(round(float(v)) for v in c)


class _Draw(pymunk.SpaceDebugDrawOptions):
    """pymunk's debug-draw callbacks rendered with pygame, y pointing down."""

    def __init__(self, surface: pygame.Surface):
        self.surface = surface
        super().__init__()

    def draw_circle(self, pos, angle, radius, outline_color, fill_color) -> None:
        p = _px(pos)
        pygame.draw.circle(self.surface, fill_color.as_int(), p, round(radius), 0)
        pygame.draw.circle(self.surface, _lighter(fill_color), p, round(radius - 4), 0)

    def draw_segment(self, a, b, color) -> None:
        pygame.draw.aalines(self.surface, color.as_int(), False, [_px(a), _px(b)])

    def draw_fat_segment(self, a, b, radius, outline_color, fill_color) -> None:
        p1, p2 = _px(a), _px(b)
        color = fill_color.as_int()
        width = round(max(1, radius * 2))
        pygame.draw.lines(self.surface, color, False, [p1, p2], width)
        if width <= 2:
            return
        ox, oy = abs(p2[1] - p1[1]), abs(p2[0] - p1[0])
        if ox == 0 and oy == 0:
            return
        k = radius / (ox * ox + oy * oy) ** 0.5
        ox, oy = round(ox * k), round(oy * k)
        quad = [(p1[0] - ox, p1[1] - oy), (p1[0] + ox, p1[1] + oy)]
        quad += [(p2[0] + ox, p2[1] + oy), (p2[0] - ox, p2[1] - oy)]
        pygame.draw.polygon(self.surface, color, quad)
        pygame.draw.circle(self.surface, color, p1, round(radius))
        pygame.draw.circle(self.surface, color, p2, round(radius))

    def draw_polygon(self, verts, radius, outline_color, fill_color) -> None:
        points = [_px(v) for v in verts]
        pygame.draw.polygon(self.surface, _lighter(fill_color), points + points[:1])
        for i in range(len(verts)):
            a, b = verts[i], verts[(i + 1) % len(verts)]
            self.draw_fat_segment(a, b, OUTLINE, fill_color, fill_color)

    def draw_dot(self, size, pos, color) -> None:
        pygame.draw.circle(self.surface, color.as_int(), _px(pos), round(size), 0)


def draw_canvas(space: pymunk.Space, block: pymunk.Body, goal_pose=None) -> np.ndarray:
    """The benchmark's 224 px frame of `space`; the goal T (LightGreen) drawn under it at
    `goal_pose` (x, y, angle) unless None."""
    surface = pygame.Surface((WINDOW, WINDOW))
    surface.fill(BACKGROUND)
    if goal_pose is not None:
        ghost = pymunk.Body(1, 1)
        ghost.position = (float(goal_pose[0]), float(goal_pose[1]))
        ghost.angle = float(goal_pose[2])
        for shape in block.shapes:
            pts = [_px(ghost.local_to_world(v)) for v in shape.get_vertices()]
            pygame.draw.polygon(surface, GOAL_COLOR, pts + pts[:1])
    space.debug_draw(_Draw(surface))
    img = np.transpose(np.array(pygame.surfarray.pixels3d(surface)), (1, 0, 2))
    return cv2.resize(img, (CANVAS, CANVAS))
