//! The page: one self-contained HTML file (inline CSS and SVG, no scripts, no network).

pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A page with a title, a subtitle line and sections of HTML.
pub fn page(title: &str, subtitle: &str, sections: &[(String, String)]) -> String {
    let mut body = String::new();
    for (heading, html) in sections {
        body.push_str(&format!(
            "<section><h2>{}</h2>\n{html}\n</section>\n",
            escape(heading)
        ));
    }
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>{t}</title><style>{CSS}</style></head>\n<body><header><h1>{t}</h1>\
         <p class=\"sub\">{s}</p></header>\n<main>\n{body}</main>\n<footer>mpcfolio {v}</footer>\
         </body></html>\n",
        t = escape(title),
        s = subtitle,
        v = env!("CARGO_PKG_VERSION"),
    )
}

/// A table from a header and rows of (already escaped) HTML cells.
pub fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut out = String::from("<div class=\"scroll\"><table><thead><tr>");
    for h in header {
        out.push_str(&format!("<th>{}</th>", escape(h)));
    }
    out.push_str("</tr></thead><tbody>");
    for r in rows {
        out.push_str("<tr>");
        for c in r {
            out.push_str(&format!("<td>{c}</td>"));
        }
        out.push_str("</tr>");
    }
    out.push_str("</tbody></table></div>");
    out
}

/// Figures side by side, wrapping on narrow screens.
pub fn figures(svgs: &[String]) -> String {
    let mut out = String::from("<div class=\"figs\">");
    for s in svgs {
        out.push_str(&format!("<figure>{s}</figure>"));
    }
    out.push_str("</div>");
    out
}

pub fn num(v: Option<f64>, digits: usize) -> String {
    v.filter(|v| v.is_finite())
        .map_or("—".into(), |v| format!("{v:.digits$}"))
}

const CSS: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;\
margin:0;color:#222;background:#fafafa}header{background:#1f3b57;color:#fff;padding:18px 32px}\
h1{margin:0;font-size:24px}.sub{margin:6px 0 0;color:#d6e2ee;font-size:14px}\
main{padding:8px 32px 32px;max-width:1400px}section{background:#fff;border:1px solid #e3e3e3;\
border-radius:6px;padding:12px 20px;margin:16px 0}h2{font-size:18px;margin:4px 0 12px;\
color:#1f3b57}table{border-collapse:collapse;font-size:13px;margin:8px 0}th,td{border-bottom:\
1px solid #e6e6e6;padding:4px 10px;text-align:left;vertical-align:top}th{background:#f2f5f8}\
td.n{text-align:right;font-variant-numeric:tabular-nums}.figs{display:flex;flex-wrap:wrap;\
gap:12px}figure{margin:0}.empty{color:#888;font-style:italic}.fail{color:#b00020}\
.scroll{overflow-x:auto}.good{color:#1b7f3b;font-weight:600}pre{background:#f6f8fa;padding:8px;font-size:12px;\
overflow-x:auto}footer{color:#999;font-size:12px;padding:0 32px 24px}p{font-size:14px}";
