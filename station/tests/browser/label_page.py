"""Drives the labeling page in headless Debian Chromium (selenium + chromedriver) as a person
would: for each image, set the face with `t` and click the anchor (before or after the click,
alternately), go on with `n`; on the first image a click on the bare table comes first, and the
page must warn that adapt would refuse it; on the second, zoom in with `+`, pan by a drag (which
must not label) and click the anchor again at the zoom; on the last image clear the label with
`x`, accept the model's proposal with `a`, then set the face and click it again; then every
thumbnail shows labeled and one goes back to its image. The rule shown follows the face.

usage: label_page.py URL TRUTH_JSON SCREENSHOT_PNG [--label-only]
--label-only: stop once every image is labeled (a server that ends when the labels are complete,
as `agile-station fewshot`'s does, is gone for the clearing and accepting that follow).
TRUTH_JSON: [{"file": ..., "face": "front"|"back", "anchor_px": [x, y]}, ...] in page order.
Prints one JSON line per action; exits non-zero on any failure.
"""
import json
import sys
import tempfile
import time

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

url, truth_path, shot_path = sys.argv[1], sys.argv[2], sys.argv[3]
label_only = sys.argv[4:] == ["--label-only"]
truth = json.load(open(truth_path))

opts = webdriver.ChromeOptions()
opts.binary_location = "/usr/bin/chromium"
for a in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
          "--disable-background-networking", "--disable-component-update", "--disable-sync",
          "--disable-dev-shm-usage", "--window-size=1000,900",
          "--user-data-dir=" + tempfile.mkdtemp(prefix="agile-chromium-")]:
    opts.add_argument(a)
driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
wait = WebDriverWait(driver, 10)
try:
    driver.get(url)
    wait.until(lambda d: d.find_element(By.ID, "status").get_attribute("class") == "ready")
    canvas = driver.find_element(By.ID, "view")

    def face_shown():
        return driver.find_element(By.ID, "face").text

    def key(k):
        ActionChains(driver).send_keys(k).perform()

    def saved(file, face, labeled):
        # The page replaces its state with the server's answer after each save.
        js = ("const s = shots.find(s => s.file === arguments[0]);"
              "return document.getElementById('status').className === 'saved' && s && s.label"
              " && s.label.face === arguments[1] && shots.filter(t => t.label).length === arguments[2];")
        wait.until(lambda d: d.execute_script(js, file, face, labeled))

    def click(px):
        w = int(canvas.get_attribute("width"))
        h = int(canvas.get_attribute("height"))
        # Where the image pixel is on the canvas at the page's zoom and pan.
        x, y = driver.execute_script("return toCanvas(arguments[0], arguments[1])", px[0], px[1])
        # Offsets are from the element's centre (W3C actions), in whole CSS pixels.
        dx, dy = round(x - w / 2), round(y - h / 2)
        assert abs(dx) < w / 2 and abs(dy) < h / 2, (px, x, y)
        driver.execute_script("document.getElementById('status').className = ''")
        ActionChains(driver).move_to_element_with_offset(canvas, dx, dy).click().perform()

    def rule_says(face):
        text = driver.find_element(By.ID, "rule").text
        assert ("centroid" in text and "Front" in text) if face == "front" else \
            ("rim" in text and "Back" in text), (face, text)

    def warning():
        return driver.find_element(By.ID, "warning").text

    for i, t in enumerate(truth):
        wait.until(lambda d: d.find_element(By.ID, "file").text == t["file"])
        if i % 2 == 0:  # face first, then the click
            while face_shown() != t["face"]:
                key("t")
            if i == 0:  # a slip onto the bare table first: taken, and the page says adapt would refuse it
                click([3, 3])
                wait.until(lambda d: "does not see a part" in warning())
                assert "adapt would refuse" in driver.find_element(By.ID, "count").text, \
                    driver.find_element(By.ID, "count").text
                print(json.dumps({"warned": t["file"], "warning": warning()}), flush=True)
            click(t["anchor_px"])
            saved(t["file"], t["face"], i + 1)
        else:  # click first, then toggle the saved label until it shows the right face
            click(t["anchor_px"])
            wait.until(lambda d: d.execute_script(
                "return document.getElementById('status').className === 'saved'"))
            while face_shown() != t["face"]:
                driver.execute_script("document.getElementById('status').className = ''")
                key("t")
                wait.until(lambda d: d.execute_script(
                    "return document.getElementById('status').className === 'saved'"))
            saved(t["file"], t["face"], i + 1)
            if i == 1:  # zoom in around the label, pan by a drag (no label from it), click again
                key("+")
                key("+")
                wait.until(lambda d: d.find_element(By.ID, "zoom").text == "zoom 2.3×")
                label_before = driver.execute_script("return current().label.anchor_px")
                before = driver.execute_script("return [cx, cy]")
                # Drag toward the side with room to pan into.
                step = 30 if before[0] > int(canvas.get_attribute("width")) / 2 else -30
                ActionChains(driver).move_to_element(canvas).click_and_hold() \
                    .move_by_offset(step, 0).move_by_offset(step, 0).release().perform()
                after = driver.execute_script("return [cx, cy]")
                assert abs(after[0] - before[0]) > 10, (before, after)
                time.sleep(0.3)  # a save the drag wrongly sent would have come back by now
                assert driver.execute_script("return current().label.anchor_px") == label_before
                click(t["anchor_px"])
                saved(t["file"], t["face"], i + 1)
                print(json.dumps({"zoomed": t["file"], "view": after}), flush=True)
                key("0")
                wait.until(lambda d: d.find_element(By.ID, "zoom").text == "zoom 1×")
        wait.until(lambda d: warning() == "")
        rule_says(t["face"])
        print(json.dumps({"labeled": t["file"], "face": face_shown()}), flush=True)
        if i + 1 < len(truth):
            key("n")

    if label_only:
        driver.save_screenshot(shot_path)
        sys.exit(0)
    last = truth[-1]
    driver.execute_script("document.getElementById('status').className = ''")
    key("x")
    wait.until(lambda d: d.execute_script(
        "return document.getElementById('status').className === 'saved'"
        " && shots.filter(t => t.label).length === arguments[0]", len(truth) - 1))
    print(json.dumps({"cleared": last["file"]}), flush=True)
    # The model's proposal, accepted with `a`, becomes the label as it was proposed.
    wait.until(lambda d: "a accepts" in d.find_element(By.ID, "proposal").text)
    driver.execute_script("document.getElementById('status').className = ''")
    key("a")
    wait.until(lambda d: d.execute_script(
        "const s = current(), p = proposals[s.file];"
        "return document.getElementById('status').className === 'saved' && s.label && p"
        " && s.label.face === p.face && s.label.anchor_px[0] === p.anchor_px[0]"
        " && s.label.anchor_px[1] === p.anchor_px[1];"))
    print(json.dumps({"accepted": last["file"],
                      "proposal": driver.find_element(By.ID, "proposal").text}), flush=True)
    driver.execute_script("document.getElementById('status').className = ''")
    key("x")
    wait.until(lambda d: d.execute_script(
        "return document.getElementById('status').className === 'saved' && !current().label"))
    while face_shown() != last["face"]:
        key("t")
    click(last["anchor_px"])
    saved(last["file"], last["face"], len(truth))
    print(json.dumps({"relabeled": last["file"]}), flush=True)
    # The thumbnails: every image labeled; a click on the first goes back to it.
    wait.until(lambda d: len(d.find_elements(By.CSS_SELECTOR, "#strip img.labeled")) == len(truth))
    driver.find_elements(By.CSS_SELECTOR, "#strip img")[0].click()
    wait.until(lambda d: d.find_element(By.ID, "file").text == truth[0]["file"])
    driver.save_screenshot(shot_path)
finally:
    driver.quit()
