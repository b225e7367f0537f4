/* The right-button menu, drawn in the window (GLFW has no pop-up menus).
 * Entries as the original's GLUT menu (rt-cli.md 3) plus the project's new
 * settings; every entry also has a key (shown on its right). */
#include <string.h>

#include "view/view.h"

#define ITEM_H 14
#define PAD 4

static const view_menu_item file_items[] = {
    {"Open...", "o", ACT_OPEN, NULL, 0},
    {"Reload", "l", ACT_RELOAD, NULL, 0},
    {"Save Image...", "i", ACT_SAVE_IMAGE, NULL, 0},
    {"Save RayFile...", "w", ACT_SAVE_RAY, NULL, 0},
};

static const view_menu_item render_items[] = {
    {"Raytrace", "r", ACT_RAYTRACE, NULL, 0},
    {"Image Size...", "z", ACT_SIZE, NULL, 0},
    {"Jittering...", "j", ACT_JITTER, NULL, 0},
    {"Shadow Rays...", "h", ACT_SHADOW_RAYS, NULL, 0},
    {"Recursive Depth...", "d", ACT_DEPTH, NULL, 0},
    {"Contribution Limit...", "c", ACT_CONTRIBUTION, NULL, 0},
    {"Focal Blur Rays...", "f", ACT_BLUR_RAYS, NULL, 0},
    {"Fisheye Angle...", "e", ACT_FISHEYE, NULL, 0},
    {"Light Radius...", "a", ACT_LIGHT_RADIUS, NULL, 0},
    {"Seed...", "s", ACT_SEED, NULL, 0},
};

static const view_menu_item option_items[] = {
    {"Toggle Lighting", "1", ACT_TOGGLE_LIGHTING, NULL, 0},
    {"Toggle Transforms", "2", ACT_TOGGLE_TRANSFORMS, NULL, 0},
    {"Toggle Textures", "3", ACT_TOGGLE_TEXTURES, NULL, 0},
    {"Toggle Bump Maps", "4 b", ACT_TOGGLE_BUMP, NULL, 0},
    {"Toggle Transparency", "5", ACT_TOGGLE_TRANSPARENCY, NULL, 0},
    {"Toggle Backface Culling", "6", ACT_TOGGLE_CULLING, NULL, 0},
    {"Toggle Color Shadows", "7 k", ACT_TOGGLE_COLOR_SHADOWS, NULL, 0},
    {"Toggle Progressive", "8", ACT_TOGGLE_PROGRESSIVE, NULL, 0},
};

#define N(a) ((int)(sizeof a / sizeof a[0]))

static const view_menu_item top_items[] = {
    {"File", ">", ACT_SUBMENU, file_items, N(file_items)},
    {"Render", ">", ACT_SUBMENU, render_items, N(render_items)},
    {"Options", ">", ACT_SUBMENU, option_items, N(option_items)},
    {"Print Options", "p", ACT_PRINT_OPTIONS, NULL, 0},
    {"Help", "?", ACT_HELP, NULL, 0},
    {"Quit", "q", ACT_QUIT, NULL, 0},
};

static void layout(view_menu_level *l, const view_menu_item *items, int n)
{
    int label = 0, key = 0;
    for (int i = 0; i < n; i++) {
        int a = (int)strlen(items[i].label), b = (int)strlen(items[i].key);
        if (a > label) label = a;
        if (b > key) key = b;
    }
    l->items = items;
    l->n = n;
    l->w = 2 * PAD + (label + 2 + key) * VIEW_FONT_W;
    l->h = 2 * PAD + n * ITEM_H;
    l->hover = -1;
}

static int clampi(int v, int lo, int hi) { return v > hi ? hi : v < lo ? lo : v; }

static void place(view_menu_level *l, int x, int y, int winw, int winh)
{
    l->x = clampi(x, 0, winw - l->w > 0 ? winw - l->w : 0);
    l->y = clampi(y, 0, winh - l->h > 0 ? winh - l->h : 0);
}

void view_menu_open(view_menu *m, double x, double y, int winw, int winh)
{
    memset(m, 0, sizeof *m);
    m->open = 1;
    m->nlevels = 1;
    layout(&m->level[0], top_items, N(top_items));
    place(&m->level[0], (int)x, (int)y, winw, winh);
    m->press_x = x, m->press_y = y;
}

static int item_at(const view_menu_level *l, double x, double y)
{
    if (x < l->x || x >= l->x + l->w || y < l->y + PAD || y >= l->y + l->h - PAD) return -1;
    int i = (int)((y - l->y - PAD) / ITEM_H);
    return i >= 0 && i < l->n ? i : -1;
}

static int inside(const view_menu_level *l, double x, double y)
{
    return x >= l->x && x < l->x + l->w && y >= l->y && y < l->y + l->h;
}

int view_menu_inside(const view_menu *m, double x, double y)
{
    for (int k = 0; k < m->nlevels; k++)
        if (inside(&m->level[k], x, y)) return 1;
    return 0;
}

void view_menu_motion(view_menu *m, double x, double y, int winw, int winh)
{
    if (!m->open) return;
    if (m->nlevels > 1 && inside(&m->level[1], x, y)) {
        m->level[1].hover = item_at(&m->level[1], x, y);
        return;
    }
    view_menu_level *top = &m->level[0];
    int i = item_at(top, x, y);
    if (i < 0) { /* outside: keep an open submenu, drop the highlight */
        if (m->nlevels > 1) m->level[1].hover = -1;
        return;
    }
    if (i == top->hover && m->nlevels > 1) return;
    top->hover = i;
    const view_menu_item *it = &top->items[i];
    if (it->action != ACT_SUBMENU) {
        m->nlevels = 1;
        return;
    }
    view_menu_level *sub = &m->level[1];
    layout(sub, it->sub, it->nsub);
    int sx = top->x + top->w - 2;
    if (sx + sub->w > winw && top->x - sub->w + 2 >= 0) sx = top->x - sub->w + 2; /* no room on the right */
    place(sub, sx, top->y + PAD + i * ITEM_H - PAD, winw, winh);
    m->nlevels = 2;
}

view_action view_menu_hit(const view_menu *m, double x, double y)
{
    for (int k = m->nlevels - 1; k >= 0; k--) {
        const view_menu_level *l = &m->level[k];
        if (!inside(l, x, y)) continue;
        int i = item_at(l, x, y);
        if (i < 0 || l->items[i].action == ACT_SUBMENU) return ACT_NONE;
        return l->items[i].action;
    }
    return ACT_NONE;
}

int view_menu_find(const view_menu *m, int lvl, const char *label, double *x, double *y)
{
    if (lvl >= m->nlevels) return -1;
    const view_menu_level *l = &m->level[lvl];
    for (int i = 0; i < l->n; i++) {
        /* "Raytrace" matches "Raytrace"; "Image Size" matches "Image Size..." */
        size_t n = strlen(label);
        if (strncmp(l->items[i].label, label, n) == 0 &&
            (l->items[i].label[n] == 0 || strcmp(l->items[i].label + n, "...") == 0)) {
            *x = l->x + PAD + 2;
            *y = l->y + PAD + i * ITEM_H + ITEM_H / 2.0;
            return i;
        }
    }
    return -1;
}

static void rect(int x, int y, int w, int h, int winh)
{
    glBegin(GL_QUADS);
    glVertex2i(x, winh - y);
    glVertex2i(x, winh - y - h);
    glVertex2i(x + w, winh - y - h);
    glVertex2i(x + w, winh - y);
    glEnd();
}

void view_menu_draw(const view_menu *m, int winw, int winh)
{
    if (!m->open) return;
    glMatrixMode(GL_PROJECTION);
    glLoadIdentity();
    glOrtho(0, winw, 0, winh, -1, 1);
    glMatrixMode(GL_MODELVIEW);
    glLoadIdentity();
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_LIGHTING);
    glDisable(GL_TEXTURE_2D);
    for (int k = 0; k < m->nlevels; k++) {
        const view_menu_level *l = &m->level[k];
        glColor3f(0.35f, 0.35f, 0.38f);
        rect(l->x, l->y, l->w, l->h, winh);
        glColor3f(0.88f, 0.88f, 0.86f);
        rect(l->x + 1, l->y + 1, l->w - 2, l->h - 2, winh);
        for (int i = 0; i < l->n; i++) {
            int iy = l->y + PAD + i * ITEM_H;
            int on = i == l->hover;
            if (on) {
                glColor3f(0.2f, 0.35f, 0.65f);
                rect(l->x + 2, iy, l->w - 4, ITEM_H, winh);
                glColor3f(1, 1, 1);
            } else {
                glColor3f(0.05f, 0.05f, 0.05f);
            }
            view_text(l->x + PAD, iy + 1, winh, l->items[i].label);
            const char *key = l->items[i].key;
            if (!on) glColor3f(0.35f, 0.35f, 0.45f);
            view_text(l->x + l->w - PAD - (int)strlen(key) * VIEW_FONT_W, iy + 1, winh, key);
        }
    }
}
