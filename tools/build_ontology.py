"""Build src/fallguard/data/ontology.json: COCO and ImageNet classes -> hazard categories.

The category of a class is read off the WordNet 3.0 noun hierarchy: walk the
hypernyms (``@`` and instance ``@i`` pointers) of the class's synset breadth-first and
take the category of the nearest *root synset* in ``ROOTS`` (ties: the earlier root of
the table). ImageNet wnids ``nXXXXXXXX`` are WordNet noun synset offsets. COCO names
are mapped to a synset by ``COCO_SYNSETS`` (the first noun sense of the name, except
where that sense is another thing: "mouse" the animal, "bat" the animal, "kite" the
bird). ``OVERRIDES`` fixes the few classes whose hierarchy is wrong for a fall-hazard
detector; each says why.

Each class also gets ``size_m``: the plausible range [min, max] of its largest extent
(metres) as a depth camera measures it, from the nearest ancestor in ``SIZE_ROOTS``
(walked like the categories), else per-class ``COCO_SIZES``, else its category's
``CATEGORY_SIZES``. The figures are typical real sizes (manufacturer dimensions, field
guides: the leg span of an orb-weaver spider, the shoulder length of a dog breed group)
rounded outwards; the naming and fusion stages drop a label whose range the measured
size is far outside (see ``fallguard.naming.config.NamingConfig``).

Needs the WordNet database (Debian: ``apt-get install wordnet-base``, files under
/usr/share/wordnet). The runtime never needs WordNet: the generated JSON is committed.

Usage: python tools/build_ontology.py [--wordnet /usr/share/wordnet] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
from collections import deque
from pathlib import Path

from fallguard.vocab.categories import CATEGORIES

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "src" / "fallguard" / "data"


# (category, synset offset, lemma for the reader). Order breaks ties of equal distance.
ROOTS: tuple[tuple[str, str, str], ...] = (
    ("person", "00007846", "person"),
    ("animal", "00015388", "animal"),
    ("footwear", "03380867", "footwear (clothing)"),
    ("footwear", "03381126", "footwear (covering)"),
    ("furniture", "03405725", "furniture"),
    ("bottle/cup", "02876657", "bottle"),
    ("bottle/cup", "03241496", "drinking vessel"),
    ("bottle/cup", "03147509", "cup"),
    ("bottle/cup", "03438257", "glass (drinking)"),
    ("bottle/cup", "03593526", "jar"),
    ("bottle/cup", "03950228", "pitcher"),
    ("bottle/cup", "03603722", "jug"),
    ("bag/container", "02773838", "bag"),
    ("bag/container", "02774152", "bag (luggage)"),
    ("bag/container", "02883344", "box"),
    ("bag/container", "02909870", "bucket"),
    ("bag/container", "02974697", "case (portable container)"),
    ("bag/container", "04531098", "vessel"),
    ("bag/container", "02801938", "basket"),
    ("bag/container", "03094503", "container"),
    ("book/paper", "02870526", "book (physical object)"),
    ("book/paper", "06589574", "publication"),
    ("book/paper", "14974264", "paper"),
    ("book/paper", "06410904", "book (written work)"),
    ("toy", "03964744", "plaything"),
    ("toy", "02778669", "ball"),
    ("toy", "03414162", "game equipment"),
    ("toy", "04285146", "sports equipment"),
    ("toy", "04285622", "sports implement"),
    ("cable/electronics", "03278248", "electronic equipment"),
    ("cable/electronics", "03269401", "electrical device"),
    ("cable/electronics", "03997484", "power tool"),
    ("cable/electronics", "03082979", "computer"),
    ("cable/electronics", "03528263", "home appliance"),
    ("cable/electronics", "03277771", "electronic device"),
    ("cable/electronics", "03926148", "photographic equipment"),
    ("cable/electronics", "02934168", "cable (conductor)"),
    ("cable/electronics", "03106898", "cord (household conductor)"),
    ("cable/electronics", "04594489", "wire (conductor)"),
    ("clothing/textile", "03051540", "clothing"),
    ("clothing/textile", "03309808", "fabric"),
    ("clothing/textile", "03366823", "floor cover"),
    ("food", "00021265", "food (nutrient)"),
    ("food", "07555863", "food (solid)"),
    ("plant", "00017222", "plant"),
    ("plant", "13086908", "plant part"),
    ("plant", "12992868", "fungus"),
    ("vehicle", "04524313", "vehicle"),
    ("vehicle", "04576211", "wheeled vehicle"),
    ("vehicle", "04019101", "public transport"),
    ("vehicle", "03100490", "conveyance"),
)

# Plausible largest extent (m) per category, when no finer table says more. "other" is
# whatever no label names: any size.
CATEGORY_SIZES: dict[str, tuple[float, float]] = {
    "animal": (0.003, 7.0),
    "person": (0.4, 2.2),
    "furniture": (0.3, 3.5),
    "footwear": (0.08, 0.6),
    "clothing/textile": (0.05, 3.0),
    "cable/electronics": (0.02, 2.5),
    "book/paper": (0.05, 0.7),
    "toy": (0.02, 2.0),
    "bag/container": (0.04, 2.0),
    "bottle/cup": (0.04, 0.6),
    "plant": (0.02, 4.0),
    "food": (0.01, 0.7),
    "vehicle": (0.4, 25.0),
    "other": (0.0, 100.0),
}

# Finer ranges by WordNet ancestor (offset, (min, max), lemma); nearest ancestor wins,
# ties: the earlier entry. Leg spans for arthropods, body length for vertebrates.
SIZE_ROOTS: tuple[tuple[str, tuple[float, float], str], ...] = (
    ("01774750", (0.05, 0.3), "tarantula"),
    ("01769347", (0.005, 0.08), "arachnid"),
    ("02159955", (0.003, 0.2), "insect"),
    ("01767661", (0.01, 0.8), "arthropod"),
    ("01729333", (0.2, 3.0), "colubrid snake"),
    ("02084071", (0.2, 1.3), "dog"),
    ("02121808", (0.25, 1.0), "domestic cat"),
    ("02120997", (0.25, 3.5), "feline"),
    ("01503061", (0.08, 1.6), "bird"),
    ("02512053", (0.03, 3.0), "fish"),
    ("02374451", (1.5, 3.2), "horse"),
    ("02401031", (0.8, 3.5), "bovid"),
    ("02503517", (2.5, 7.5), "elephant"),
    ("02131653", (0.9, 3.0), "bear"),
    ("02329401", (0.05, 0.6), "rodent"),
    ("03147509", (0.05, 0.2), "cup"),
    ("03438257", (0.06, 0.3), "glass (drinking)"),
    ("02876657", (0.06, 0.5), "bottle"),
)

# Per COCO class where the category's range is too wide to tell (a 25 cm "toilet").
COCO_SIZES: dict[str, tuple[float, float]] = {
    "bicycle": (1.2, 2.0),
    "car": (2.5, 6.0),
    "motorcycle": (1.5, 2.6),
    "traffic light": (0.4, 1.5),
    "fire hydrant": (0.5, 1.2),
    "stop sign": (0.5, 1.0),
    "parking meter": (1.0, 1.8),
    "bench": (0.8, 3.0),
    "cat": (0.25, 1.0),
    "sheep": (0.8, 1.8),
    "cow": (1.2, 3.0),
    "zebra": (1.8, 3.0),
    "giraffe": (3.0, 6.0),
    "backpack": (0.25, 0.8),
    "umbrella": (0.25, 1.4),
    "handbag": (0.15, 0.6),
    "tie": (0.3, 1.6),
    "suitcase": (0.4, 1.0),
    "frisbee": (0.2, 0.3),
    "skis": (1.0, 2.2),
    "snowboard": (1.0, 1.8),
    "sports ball": (0.04, 0.3),
    "baseball bat": (0.6, 1.1),
    "baseball glove": (0.2, 0.4),
    "skateboard": (0.5, 1.1),
    "surfboard": (1.5, 3.5),
    "tennis racket": (0.5, 0.8),
    "wine glass": (0.1, 0.3),
    "fork": (0.12, 0.25),
    "knife": (0.1, 0.4),
    "spoon": (0.1, 0.25),
    "bowl": (0.08, 0.45),
    "chair": (0.4, 1.4),
    "couch": (1.2, 3.5),
    "bed": (1.4, 2.4),
    "dining table": (0.6, 3.5),
    "toilet": (0.5, 1.0),
    "tv": (0.4, 2.2),
    "laptop": (0.25, 0.5),
    "mouse": (0.05, 0.15),
    "remote": (0.1, 0.3),
    "keyboard": (0.25, 0.6),
    "cell phone": (0.1, 0.2),
    "microwave": (0.35, 0.7),
    "oven": (0.5, 1.2),
    "toaster": (0.2, 0.45),
    "sink": (0.35, 1.5),
    "refrigerator": (0.5, 2.2),
    "book": (0.08, 0.5),
    "clock": (0.08, 0.8),
    "vase": (0.08, 1.0),
    "scissors": (0.08, 0.3),
    "teddy bear": (0.1, 1.5),
    "hair drier": (0.15, 0.35),
    "toothbrush": (0.12, 0.25),
}

# COCO name -> WordNet noun synset offset.
COCO_SYNSETS: dict[str, str] = {
    "person": "00007846",
    "bicycle": "02834778",
    "car": "02958343",
    "motorcycle": "03790512",
    "airplane": "02691156",
    "bus": "02924116",
    "train": "04468005",
    "truck": "04490091",
    "boat": "02858304",
    "traffic light": "06874185",
    "fire hydrant": "03346898",
    "stop sign": "06794110",
    "parking meter": "03891332",
    "bench": "02828884",
    "bird": "01503061",
    "cat": "02121620",
    "dog": "02084071",
    "horse": "02374451",
    "sheep": "02411705",
    "cow": "01887787",
    "elephant": "02503517",
    "bear": "02131653",
    "zebra": "02391049",
    "giraffe": "02439033",
    "backpack": "02769748",
    "umbrella": "04507155",
    "handbag": "02774152",
    "tie": "03815615",
    "suitcase": "02773838",
    "frisbee": "03397947",
    "skis": "04228054",
    "snowboard": "04251791",
    "sports ball": "02778669",
    "kite": "03621473",
    "baseball bat": "02799175",
    "baseball glove": "02800213",
    "skateboard": "04225987",
    "surfboard": "04363559",
    "tennis racket": "04409806",
    "bottle": "02876657",
    "wine glass": "03443371",
    "cup": "03147509",
    "fork": "03383948",
    "knife": "03623556",
    "spoon": "04284002",
    "bowl": "02880940",
    "banana": "07753592",
    "apple": "07739125",
    "sandwich": "07695965",
    "orange": "07747607",
    "broccoli": "07714990",
    "carrot": "07730207",
    "hot dog": "07697537",
    "pizza": "07873807",
    "donut": "07639069",
    "cake": "07628870",
    "chair": "03001627",
    "couch": "04256520",
    "potted plant": "00017222",
    "bed": "02818832",
    "dining table": "03201208",
    "toilet": "04446521",
    "tv": "04405907",
    "laptop": "03642806",
    "mouse": "03793489",
    "remote": "04074963",
    "keyboard": "03614007",
    "cell phone": "02992529",
    "microwave": "03761084",
    "oven": "03862676",
    "toaster": "04442312",
    "sink": "04223580",
    "refrigerator": "04070727",
    "book": "02870526",
    "clock": "03046257",
    "vase": "04522168",
    "scissors": "04148054",
    "teddy bear": "04399382",
    "hair drier": "03483316",
    "toothbrush": "04453156",
}

# The two spellings of COCO names in circulation (darknet's coco.names / the papers').
COCO_ALIASES: dict[str, str] = {
    "motorbike": "motorcycle",
    "aeroplane": "airplane",
    "sofa": "couch",
    "pottedplant": "potted plant",
    "diningtable": "dining table",
    "tvmonitor": "tv",
}

# wnid or COCO name -> (category, why). Only where the hierarchy is wrong for our purpose.
_CABLE_LIKE = "what an ImageNet classifier calls a cable lying on the floor"
_GENERIC_DEVICE = "electric device filed under the generic 'device' synset"
_FIXTURE = "a fixed appliance or fixture of the home: it stands like furniture, by a wall"
OVERRIDES: dict[str, tuple[str, str]] = {
    "n03710637": ("clothing/textile", "maillot (tights) is hosiery, filed under footwear"),
    "n07248320": ("book/paper", "book jacket: in a home image it is a book"),
    "n07565083": ("book/paper", "a menu is printed paper, filed under food"),
    "n02840245": ("book/paper", "ring binder of paper"),
    "n03291819": ("book/paper", "envelope is paper, filed under container"),
    "n06785654": ("book/paper", "crossword puzzle is printed paper, filed under toy (puzzle)"),
    "n07930864": ("bottle/cup", "a cup of a drink, filed under food"),
    "n02999410": ("cable/electronics", _CABLE_LIKE),
    "n03065424": ("cable/electronics", _CABLE_LIKE),
    "n03627232": ("cable/electronics", _CABLE_LIKE),
    "n03938244": ("clothing/textile", "pillow is a textile cushion"),
    "n04033995": ("clothing/textile", "quilt is bedding textile"),
    "n03045698": ("clothing/textile", "cloak is a garment"),
    "n04229816": ("clothing/textile", "ski mask is a garment"),
    "n03982430": ("furniture", "a pool table stands like a table"),
    "n03944341": ("toy", "pinwheel is a toy"),
    "n03445924": ("vehicle", "golfcart is a motor vehicle, filed under golf equipment"),
    "n04074963": ("cable/electronics", _GENERIC_DEVICE),
    "n04505470": ("cable/electronics", _GENERIC_DEVICE),
    "n04264628": ("cable/electronics", _GENERIC_DEVICE),
    "n04041544": ("cable/electronics", _GENERIC_DEVICE),
    "n04404412": ("cable/electronics", _GENERIC_DEVICE),
    "n03271574": ("cable/electronics", _GENERIC_DEVICE),
    "n03483316": ("cable/electronics", _GENERIC_DEVICE),
    "n03492542": ("cable/electronics", _GENERIC_DEVICE),
    "n04372370": ("cable/electronics", _GENERIC_DEVICE),
    "n04265275": ("cable/electronics", _GENERIC_DEVICE),
    "n03133878": ("cable/electronics", _GENERIC_DEVICE),
    "n04286575": ("cable/electronics", _GENERIC_DEVICE),
    "n03529860": ("cable/electronics", _GENERIC_DEVICE),
    "n04009552": ("cable/electronics", _GENERIC_DEVICE),
    "n03924679": ("cable/electronics", _GENERIC_DEVICE),
    "remote": ("cable/electronics", _GENERIC_DEVICE),
    "keyboard": ("cable/electronics", _GENERIC_DEVICE),
    "hair drier": ("cable/electronics", _GENERIC_DEVICE),
    # Fixtures and large appliances: the furniture rules (by a wall: normal; mid-room or
    # without a map: moderate), not "a thing on the floor" (high). A smaller object cannot
    # take these labels (furniture's minimum size, `[naming] min_size_m`). A radiator stays
    # "other": a piece of wall the classifier calls one is ruled out as part of the wall.
    "refrigerator": ("furniture", _FIXTURE),
    "oven": ("furniture", _FIXTURE),
    "sink": ("furniture", _FIXTURE),
    "toilet": ("furniture", _FIXTURE),
    "n04070727": ("furniture", _FIXTURE),  # refrigerator
    "n03207941": ("furniture", _FIXTURE),  # dishwasher
    "n04554684": ("furniture", _FIXTURE),  # washer
    "n04330267": ("furniture", _FIXTURE),  # stove
    "n02808440": ("furniture", _FIXTURE),  # bathtub
    "n04553703": ("furniture", _FIXTURE),  # washbasin
}


def parse_nouns(wordnet_dir: Path) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
    """Words and hypernym offsets of every noun synset in ``data.noun``."""
    words: dict[str, list[str]] = {}
    parents: dict[str, list[str]] = {}
    with open(wordnet_dir / "data.noun", encoding="latin-1") as fh:
        for line in fh:
            if line.startswith("  "):  # license header
                continue
            fields = line.split(" | ")[0].split()
            offset = fields[0]
            n_words = int(fields[3], 16)
            ws = [fields[4 + 2 * i].replace("_", " ") for i in range(n_words)]
            i = 4 + 2 * n_words
            n_ptrs = int(fields[i])
            hyper = []
            for p in range(n_ptrs):
                sym, target, pos = fields[i + 1 + 4 * p : i + 4 + 4 * p]
                if sym in ("@", "@i") and pos == "n":
                    hyper.append(target)
            words[offset] = ws
            parents[offset] = hyper
    return words, parents


def categorize(
    offset: str, parents: dict[str, list[str]], words: dict[str, list[str]]
) -> tuple[str, str, int]:
    """(category, root lemma, distance) of the nearest root ancestor; ("other", "", -1)."""
    rank = {off: i for i, (_, off, _) in enumerate(ROOTS)}
    seen = {offset: 0}
    queue = deque([offset])
    best: tuple[int, int, str] | None = None
    while queue:
        node = queue.popleft()
        dist = seen[node]
        if best is not None and dist > best[0]:
            break
        if node in rank and (best is None or (dist, rank[node]) < best[:2]):
            best = (dist, rank[node], node)
        for p in parents.get(node, []):
            if p not in seen:
                seen[p] = dist + 1
                queue.append(p)
    if best is None:
        return "other", "", -1
    cat, _, lemma = ROOTS[best[1]]
    return cat, lemma, best[0]


def size_range(
    offset: str, category: str, parents: dict[str, list[str]], coco_name: str | None = None
) -> tuple[list[float], str]:
    """([min, max] largest extent in m, where from) of a class: its nearest
    ``SIZE_ROOTS`` ancestor, else its ``COCO_SIZES`` entry, else its category's range."""
    if coco_name is not None and coco_name in COCO_SIZES:
        return list(COCO_SIZES[coco_name]), "per class"
    rank = {off: i for i, (off, _, _) in enumerate(SIZE_ROOTS)}
    seen, frontier = {offset}, [offset]
    while frontier:
        hits = sorted(rank[n] for n in frontier if n in rank)
        if hits:
            _, rng, lemma = SIZE_ROOTS[hits[0]]
            return list(rng), f"{lemma}"
        nxt = []
        for node in frontier:
            for p in parents.get(node, []):
                if p not in seen:
                    seen.add(p)
                    nxt.append(p)
        frontier = nxt
    return list(CATEGORY_SIZES[category]), f"category {category}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wordnet", type=Path, default=Path("/usr/share/wordnet"))
    ap.add_argument("--out", type=Path, default=DATA / "ontology.json")
    args = ap.parse_args()
    words, parents = parse_nouns(args.wordnet)
    for cat, off, lemma in ROOTS:
        if off not in words:
            raise SystemExit(f"root {lemma} ({cat}) n{off} is not a WordNet 3.0 noun synset")
        assert cat in CATEGORIES

    imagenet: dict[str, dict[str, object]] = {}
    for line in (DATA / "imagenet_classes.tsv").read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        index, wnid, name = line.split("\t")[:3]
        off = wnid[1:]
        if off not in words:
            raise SystemExit(f"ImageNet {wnid} ({name}) is not in WordNet 3.0")
        cat, via, dist = categorize(off, parents, words)
        entry: dict[str, object] = {"index": int(index), "name": name, "category": cat}
        entry["via"] = f"{via} ({dist} up)" if via else "no root ancestor"
        if wnid in OVERRIDES:
            entry["category"], why = OVERRIDES[wnid]
            entry["via"] = f"override: {why}"
        entry["size_m"], entry["size_via"] = size_range(off, str(entry["category"]), parents)
        imagenet[wnid] = entry

    coco: dict[str, dict[str, object]] = {}
    for name in (DATA / "coco_names.txt").read_text().split("\n"):
        name = name.strip()
        if not name:
            continue
        off = COCO_SYNSETS[COCO_ALIASES.get(name, name)]
        if off not in words:
            raise SystemExit(f"COCO {name}: n{off} is not a WordNet 3.0 noun synset")
        cat, via, dist = categorize(off, parents, words)
        entry = {"synset": f"n{off}", "wordnet": words[off][0], "category": cat}
        entry["via"] = f"{via} ({dist} up)" if via else "no root ancestor"
        if name in OVERRIDES:
            entry["category"], why = OVERRIDES[name]
            entry["via"] = f"override: {why}"
        entry["size_m"], entry["size_via"] = size_range(
            off, str(entry["category"]), parents, COCO_ALIASES.get(name, name)
        )
        coco[name] = entry
    aliases = {}
    for a, b in COCO_ALIASES.items():
        other = b if a in coco else a
        aliases[other] = a if a in coco else b

    out = {
        "schema": "fallguard.ontology",
        "version": 1,
        "generated_by": "tools/build_ontology.py from WordNet 3.0",
        "categories": list(CATEGORIES),
        "category_sizes_m": {c: list(CATEGORY_SIZES[c]) for c in CATEGORIES},
        "roots": [{"category": c, "synset": f"n{o}", "lemma": lemma} for c, o, lemma in ROOTS],
        "coco": coco,
        "coco_aliases": aliases,
        "imagenet": imagenet,
    }
    args.out.write_text(json.dumps(out, indent=1, ensure_ascii=False) + "\n")
    counts: dict[str, int] = {}
    for e in list(imagenet.values()) + list(coco.values()):
        counts[str(e["category"])] = counts.get(str(e["category"]), 0) + 1
    print(f"wrote {args.out}: {len(coco)} COCO + {len(imagenet)} ImageNet classes; {counts}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
